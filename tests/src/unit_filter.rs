//! What a systemd unit lets its service do, read from the unit file itself:
//! the system calls `SystemCallFilter=` leaves, with `SystemCallErrorNumber=`,
//! and the other settings the sandbox test checks a run against.
//!
//! Groups (`@system-service`) are expanded by `systemd-analyze syscall-filter`
//! of the systemd on this machine, so the test follows what that systemd
//! would enforce rather than a copy of its tables.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// `[Service]` (and every other section's) settings in file order; a key
/// given several times keeps every value. Comments and blank lines dropped.
pub fn unit_settings(text: &str) -> Vec<(String, String)> {
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#') && !l.starts_with(';'))
        .filter(|l| !l.starts_with('['))
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect()
}

/// Every value of `key`, in order.
pub fn values<'a>(settings: &'a [(String, String)], key: &str) -> Vec<&'a str> {
    settings.iter().filter(|(k, _)| k == key).map(|(_, v)| v.as_str()).collect()
}

/// The system calls in `@group`, nested groups expanded, by asking
/// `systemd-analyze syscall-filter`. It lists a nested group as an `@name`
/// line (systemd 252 does), which is expanded in turn; a version that
/// prints them expanded gives the same set.
pub fn expand_group(
    group: &str,
    cache: &mut BTreeMap<String, BTreeSet<String>>,
) -> BTreeSet<String> {
    if let Some(s) = cache.get(group) {
        return s.clone();
    }
    let out = Command::new("systemd-analyze")
        .args(["syscall-filter", "--no-pager", group])
        .output()
        .expect("systemd-analyze runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "systemd-analyze syscall-filter {group}: {text}");
    let mut calls = BTreeSet::new();
    // The first line repeats the group's name; the members follow indented.
    for line in text.lines().skip(1).map(str::trim) {
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if line.starts_with('@') {
            calls.extend(expand_group(line, cache));
        } else {
            calls.insert(line.to_string());
        }
    }
    assert!(!calls.is_empty(), "systemd-analyze knows no group {group}:\n{text}");
    cache.insert(group.to_string(), calls.clone());
    calls
}

/// What `SystemCallFilter=` does with one system call.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    Allowed,
    /// Refused with this errno name (`SystemCallErrorNumber=` or `name:errno`).
    Refused(String),
    /// The kernel kills the service with SIGSYS.
    Killed,
}

/// The filter as systemd builds it from the unit's `SystemCallFilter=`
/// lines: the first decides allow-list or deny-list; later lines of the
/// same kind add to the set and of the other kind take out of it; an empty
/// assignment resets. An allow-list always holds `@default` (systemd adds it).
#[derive(Debug)]
pub struct SyscallFilter {
    /// None: no filter at all.
    allow_list: Option<bool>,
    /// Allowed calls (allow-list) or denied calls with their own errno (deny-list).
    set: BTreeMap<String, Option<String>>,
    error_number: Option<String>,
}

impl SyscallFilter {
    pub fn from_unit(settings: &[(String, String)]) -> Self {
        let mut cache = BTreeMap::new();
        let mut f = SyscallFilter { allow_list: None, set: BTreeMap::new(), error_number: None };
        for value in values(settings, "SystemCallFilter") {
            if value.is_empty() {
                f.allow_list = None;
                f.set.clear();
                continue;
            }
            let (negated, list) = match value.strip_prefix('~') {
                Some(rest) => (true, rest),
                None => (false, value),
            };
            let allow_list = *f.allow_list.get_or_insert_with(|| {
                if !negated {
                    for call in expand_group("@default", &mut cache) {
                        f.set.insert(call, None);
                    }
                }
                !negated
            });
            for item in list.split_whitespace() {
                let (name, errno) = match item.split_once(':') {
                    Some((n, e)) => (n, Some(e.to_string())),
                    None => (item, None),
                };
                let calls = if name.starts_with('@') {
                    expand_group(name, &mut cache)
                } else {
                    BTreeSet::from([name.to_string()])
                };
                // An entry of the list's own kind adds; of the other kind removes.
                let adds = allow_list != negated;
                for call in calls {
                    if adds {
                        f.set.insert(call, errno.clone());
                    } else {
                        f.set.remove(&call);
                    }
                }
            }
        }
        f.error_number = values(settings, "SystemCallErrorNumber")
            .last()
            .filter(|v| !v.is_empty() && **v != "kill")
            .map(|v| v.to_string());
        f
    }

    pub fn verdict(&self, call: &str) -> Verdict {
        let denied_errno = match self.allow_list {
            None => return Verdict::Allowed,
            Some(true) if self.set.contains_key(call) => return Verdict::Allowed,
            Some(true) => None,
            Some(false) => match self.set.get(call) {
                None => return Verdict::Allowed,
                Some(errno) => errno.clone(),
            },
        };
        match denied_errno.or_else(|| self.error_number.clone()) {
            Some(e) => Verdict::Refused(e),
            None => Verdict::Killed,
        }
    }
}

/// `RestrictAddressFamilies=` as a predicate: None when unrestricted.
pub fn address_families(settings: &[(String, String)]) -> Option<(bool, BTreeSet<String>)> {
    let value = values(settings, "RestrictAddressFamilies").last().copied()?;
    let (deny, list) = match value.strip_prefix('~') {
        Some(rest) => (true, rest),
        None => (false, value),
    };
    Some((!deny, list.split_whitespace().map(str::to_string).collect()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(lines: &str) -> Vec<(String, String)> {
        unit_settings(lines)
    }

    #[test]
    fn later_lines_take_out_and_put_back() {
        if Command::new("systemd-analyze").arg("--version").output().is_err() {
            assert!(std::env::var_os("CI").is_none(), "CI must install systemd-analyze");
            return;
        }
        let s = settings(
            "[Service]\nSystemCallFilter=@system-service\nSystemCallFilter=~@privileged @resources\n",
        );
        let f = SyscallFilter::from_unit(&s);
        assert_eq!(f.verdict("read"), Verdict::Allowed);
        assert_eq!(f.verdict("setpriority"), Verdict::Killed);
        assert_eq!(f.verdict("chown"), Verdict::Killed, "@privileged nests @chown");
        let mut s2 = s.clone();
        s2.push(("SystemCallFilter".into(), "setpriority".into()));
        assert_eq!(SyscallFilter::from_unit(&s2).verdict("setpriority"), Verdict::Allowed);
        s2.push(("SystemCallErrorNumber".into(), "EPERM".into()));
        assert_eq!(
            SyscallFilter::from_unit(&s2).verdict("setrlimit"),
            Verdict::Refused("EPERM".into())
        );
        let deny = settings("SystemCallFilter=~@mount\nSystemCallFilter=~reboot:EACCES\n");
        let f = SyscallFilter::from_unit(&deny);
        assert_eq!(f.verdict("read"), Verdict::Allowed);
        assert_eq!(f.verdict("mount"), Verdict::Killed);
        assert_eq!(f.verdict("reboot"), Verdict::Refused("EACCES".into()));
    }

    #[test]
    fn families_are_read_as_written() {
        let s = settings("RestrictAddressFamilies=AF_UNIX AF_INET\n");
        let (allow, set) = address_families(&s).unwrap();
        assert!(allow && set.contains("AF_UNIX") && !set.contains("AF_NETLINK"));
    }
}
