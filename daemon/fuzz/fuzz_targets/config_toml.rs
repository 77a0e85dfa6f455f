//! A configuration file of arbitrary text: never panics; what parses and
//! validates writes back to TOML that parses to the same configuration.
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_config::Config;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(config) = Config::from_toml_str(text, "fuzz.toml") {
        let again = config.to_toml_string().expect("a valid configuration serialises");
        let back = Config::from_toml_str(&again, "written").expect("written TOML reads back");
        assert_eq!(back, config);
    }
});
