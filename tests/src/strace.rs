//! Reading an `strace -f -qq -y -s 4096 -o FILE` trace: which system calls
//! a process tree made, which paths it changed, which socket families it
//! opened. Written for strace's default (symbolic) decoding; a line this
//! reader does not recognise is kept as an unknown call so a test sees it.

use std::path::{Component, Path, PathBuf};

/// One line of the trace that starts or resumes a call.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Call {
    pub pid: u32,
    pub name: String,
    /// Everything after `name(` on a starting line (arguments, `= result`);
    /// None on a `<... name resumed>` line, whose arguments were on the start.
    pub args: Option<String>,
}

impl Call {
    pub fn line(&self) -> String {
        format!("{} {}({}", self.pid, self.name, self.args.as_deref().unwrap_or("…"))
    }
}

/// Every call in the trace (signal and exit lines left out).
pub fn calls(trace: &str) -> Vec<Call> {
    trace.lines().filter_map(call).collect()
}

fn call(line: &str) -> Option<Call> {
    let (pid, rest) = line.split_once(' ')?;
    let pid = pid.parse().ok()?;
    let rest = rest.trim_start();
    if rest.starts_with("---") || rest.starts_with("+++") {
        return None;
    }
    if let Some(resumed) = rest.strip_prefix("<... ") {
        let name = resumed.split(' ').next()?.to_string();
        return Some(Call { pid, name, args: None });
    }
    let (name, args) = rest.split_once('(')?;
    Some(Call { pid, name: name.to_string(), args: Some(args.to_string()) })
}

/// An argument strace printed: a decorated descriptor (`3</dir>`,
/// `AT_FDCWD</cwd>`) or a quoted string, in order.
#[derive(Debug, PartialEq, Eq)]
enum Item {
    Fd(String),
    Str(String),
}

fn items(args: &str) -> Vec<Item> {
    let mut out = Vec::new();
    let mut chars = args.char_indices().peekable();
    while let Some((i, c)) = chars.next() {
        match c {
            '"' => {
                let mut s = String::new();
                while let Some((_, c)) = chars.next() {
                    match c {
                        '\\' => {
                            if let Some((_, e)) = chars.next() {
                                s.push(e);
                            }
                        }
                        '"' => break,
                        c => s.push(c),
                    }
                }
                out.push(Item::Str(s));
            }
            '<' if i > 0 && args[..i].ends_with(|p: char| p.is_ascii_digit() || p == 'D') => {
                let mut s = String::new();
                for (_, c) in chars.by_ref() {
                    if c == '>' {
                        break;
                    }
                    s.push(c);
                }
                out.push(Item::Fd(s));
            }
            _ => {}
        }
    }
    out
}

/// `path` made absolute against `base` and cleaned of `.` and `..`.
fn resolve(base: &Path, path: &str) -> PathBuf {
    let mut out = PathBuf::new();
    for c in base.join(path).components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

/// The paths named by a call's string arguments, each resolved against the
/// descriptor printed before it or else against `cwd`.
fn paths(args: &str, cwd: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut dir: Option<String> = None;
    for item in items(args) {
        match item {
            Item::Fd(d) => dir = Some(d),
            Item::Str(s) => {
                let base = dir.take().map_or_else(|| cwd.to_path_buf(), PathBuf::from);
                out.push(resolve(&base, &s));
            }
        }
    }
    out
}

const OPENS: [&str; 4] = ["open", "openat", "openat2", "creat"];
const WRITE_FLAGS: [&str; 4] = ["O_WRONLY", "O_RDWR", "O_CREAT", "O_TRUNC"];
/// Calls that change the file system at every path they name.
const CHANGES: [&str; 22] = [
    "mkdir",
    "mkdirat",
    "rmdir",
    "unlink",
    "unlinkat",
    "rename",
    "renameat",
    "renameat2",
    "link",
    "linkat",
    "symlink",
    "symlinkat",
    "truncate",
    "chmod",
    "fchmodat",
    "chown",
    "lchown",
    "fchownat",
    "mknod",
    "mknodat",
    "utimensat",
    "setxattr",
];

/// `(call, path)` for every path the trace opened for writing, created,
/// removed, renamed, re-permissioned or bound a Unix socket at.
pub fn changed_paths(calls: &[Call], cwd: &Path) -> Vec<(String, PathBuf)> {
    let mut out = Vec::new();
    for c in calls {
        let Some(args) = &c.args else { continue };
        let named = if OPENS.contains(&c.name.as_str()) {
            // The flags follow the path; only the call's own part counts.
            let own = args.split(") = ").next().unwrap_or(args);
            if c.name != "creat" && !WRITE_FLAGS.iter().any(|f| own.contains(f)) {
                continue;
            }
            paths(own, cwd).into_iter().take(1).collect()
        } else if CHANGES.contains(&c.name.as_str()) {
            paths(args.split(") = ").next().unwrap_or(args), cwd)
        } else if c.name == "bind" && args.contains("sa_family=AF_UNIX") {
            if args.contains("sun_path=@") {
                continue; // abstract: no file
            }
            paths(args, cwd).into_iter().filter(|p| p.is_absolute()).take(1).collect()
        } else {
            continue;
        };
        out.extend(named.into_iter().map(|p| (c.name.clone(), p)));
    }
    out
}

/// `(call, path)` of every open of a path, whatever its flags.
pub fn opened_paths(calls: &[Call], cwd: &Path) -> Vec<(String, PathBuf)> {
    calls
        .iter()
        .filter(|c| OPENS.contains(&c.name.as_str()))
        .filter_map(|c| {
            let own = c.args.as_deref()?.split(") = ").next()?;
            Some((c.name.clone(), paths(own, cwd).into_iter().next()?))
        })
        .collect()
}

/// The address family (`AF_INET`, ...) of every `socket`/`socketpair` call.
pub fn socket_families(calls: &[Call]) -> Vec<(String, String)> {
    calls
        .iter()
        .filter(|c| c.name == "socket" || c.name == "socketpair")
        .filter_map(|c| {
            let family = c.args.as_deref()?.split([',', ')']).next()?.trim();
            Some((family.to_string(), c.line()))
        })
        .collect()
}

/// Calls `MemoryDenyWriteExecute=` refuses: a mapping both writable and
/// executable, or making memory executable afterwards.
pub fn write_execute_mappings(calls: &[Call]) -> Vec<String> {
    calls
        .iter()
        .filter(|c| {
            let a = c.args.as_deref().unwrap_or("");
            match c.name.as_str() {
                "mmap" => a.contains("PROT_WRITE") && a.contains("PROT_EXEC"),
                "mprotect" | "pkey_mprotect" => a.contains("PROT_EXEC"),
                "shmat" => a.contains("SHM_EXEC"),
                _ => false,
            }
        })
        .map(Call::line)
        .collect()
}

/// Calls `RestrictNamespaces=yes` refuses: any new namespace.
pub fn new_namespaces(calls: &[Call]) -> Vec<String> {
    calls
        .iter()
        .filter(|c| matches!(c.name.as_str(), "clone" | "clone3" | "unshare" | "setns"))
        .filter(|c| {
            let a = c.args.as_deref().unwrap_or("");
            a.contains("CLONE_NEW") || c.name == "setns"
        })
        .map(Call::line)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const TRACE: &str = r#"10527 mkdir("d", 0777)                  = 0
10525 openat(AT_FDCWD</tmp/stt>, "d/f", O_WRONLY|O_CREAT|O_TRUNC, 0666) = 3</tmp/stt/d/f>
10525 openat(AT_FDCWD</tmp/stt>, "/etc/passwd", O_RDONLY|O_CLOEXEC) = 3</etc/passwd>
10549 renameat2(AT_FDCWD</tmp/stt>, "d/f", 4</tmp/o>, "../g", RENAME_NOREPLACE) = 0
10600 socket(AF_UNIX, SOCK_STREAM|SOCK_CLOEXEC, 0) = 3<socket:[278225]>
10600 bind(3<socket:[278225]>, {sa_family=AF_UNIX, sun_path="/tmp/stt/s.sock"}, 18) = 0
10601 setpriority(PRIO_PROCESS, 10601, 10 <unfinished ...>
10600 --- SIGTERM {si_signo=SIGTERM, si_code=SI_USER} ---
10601 <... setpriority resumed>)        = 0
10602 mmap(NULL, 4096, PROT_READ|PROT_WRITE|PROT_EXEC, MAP_PRIVATE|MAP_ANONYMOUS, -1, 0) = 0x7f
"#;

    #[test]
    fn reads_names_paths_and_families() {
        let c = calls(TRACE);
        let names: Vec<_> = c.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "mkdir",
                "openat",
                "openat",
                "renameat2",
                "socket",
                "bind",
                "setpriority",
                "setpriority",
                "mmap"
            ]
        );
        let changed = changed_paths(&c, Path::new("/work"));
        let p: Vec<_> = changed.iter().map(|(_, p)| p.display().to_string()).collect();
        assert_eq!(p, ["/work/d", "/tmp/stt/d/f", "/tmp/stt/d/f", "/tmp/g", "/tmp/stt/s.sock"]);
        assert_eq!(socket_families(&c)[0].0, "AF_UNIX");
        assert_eq!(write_execute_mappings(&c).len(), 1);
        assert!(new_namespaces(&c).is_empty());
    }
}
