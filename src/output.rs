//! Where results land: files written through a temporary file renamed when
//! complete, temporaries that name their owner so a later run can clear
//! the ones a killed run left, and folder locks for campaigns.
//!
//! A temporary is `.elevib-<host>-<pid>-<random>.partial` in the target's
//! folder: a live writer's file is never taken (its pid is alive on this
//! host), and a file on a shared folder written from another host is left
//! to that host. The paths of this process's temporaries and locks are kept
//! in a registry so a Ctrl-C handler can remove them ([`remove_own_files`]).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// Environment variable (tests only): when set to a path, each finished
/// temporary file is held before its rename: the path is created (holding
/// the temporary's name) and the write waits until it is removed, 60 s at
/// most — the moment a kill test kills. Read only by a build with the
/// `test-hooks` feature, which the tests turn on (a dev-dependency of the
/// crate on itself), so no user's environment can stall a release binary.
pub const HOLD_BEFORE_RENAME: &str = "ELEVIB_TEST_HOLD_BEFORE_RENAME";

const PREFIX: &str = ".elevib-";
const SUFFIX: &str = ".partial";
const LOCK_NAME: &str = ".elevib.lock";

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path} exists; pass --force to overwrite it, or choose another name")]
    Exists { path: String },
    #[error(
        "{path} appeared while this run was computing (another elevib run writing the same file?); \
         this run's result was not written: pass --force to overwrite, or choose another name"
    )]
    AppearedMeanwhile { path: String },
    #[error("cannot {action} {path}: {cause}")]
    Io {
        action: &'static str,
        path: String,
        cause: std::io::Error,
    },
    #[error(
        "{dir} is in use by another elevib process (pid {pid} on {host}); wait for it to finish, \
         or remove {lock} if that process is gone"
    )]
    Locked {
        dir: String,
        pid: u32,
        host: String,
        lock: String,
    },
    #[error("{path} is not a regular file; elevib writes its outputs only as regular files")]
    NotAFile { path: String },
    #[error(transparent)]
    Fill(BoxError),
}

/// Whether a final rename may replace an existing file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Replace {
    Never,
    Allowed,
}

impl Replace {
    pub fn from_force(force: bool) -> Self {
        if force {
            Replace::Allowed
        } else {
            Replace::Never
        }
    }
}

static OWN_FILES: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn register(path: &Path) {
    if let Ok(mut files) = OWN_FILES.lock() {
        files.push(path.to_path_buf());
    }
}

fn unregister(path: &Path) {
    if let Ok(mut files) = OWN_FILES.lock() {
        files.retain(|p| p != path);
    }
}

/// Remove this process's temporaries and locks (for a SIGINT/SIGTERM
/// handler: the process is about to exit).
pub fn remove_own_files() {
    if let Ok(files) = OWN_FILES.lock() {
        for f in files.iter() {
            let _ = std::fs::remove_file(f);
        }
    }
}

/// This machine's name, reduced to characters safe in a file name.
pub(crate) fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length; gethostname NUL-terminates
    // or truncates within it.
    let ok = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0;
    let raw = if ok {
        let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
        String::from_utf8_lossy(&buf[..end]).into_owned()
    } else {
        String::new()
    };
    let safe: String = raw
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .take(64)
        .collect();
    if safe.is_empty() { "host".into() } else { safe }
}

/// Whether process `pid` is alive on this machine.
pub(crate) fn process_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    if pid <= 0 {
        return false;
    }
    // SAFETY: signal 0 only checks that the process exists.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// Host and pid of the process that owns temporary `name`, if it is one of ours.
fn partial_owner(name: &str) -> Option<(String, u32)> {
    let middle = name.strip_prefix(PREFIX)?.strip_suffix(SUFFIX)?;
    let mut parts = middle.rsplitn(3, '-');
    let _random = parts.next()?;
    let pid = parts.next()?.parse().ok()?;
    let host = parts.next()?.to_string();
    Some((host, pid))
}

/// A temporary file removed because its writer is gone.
#[derive(Debug, Clone, PartialEq)]
pub struct StaleFile {
    pub path: PathBuf,
    pub pid: u32,
}

/// Remove the temporaries in `dir` that killed elevib processes of this
/// host left behind; returns what was removed. A missing folder has none.
pub fn remove_stale_partials(dir: &Path) -> Vec<StaleFile> {
    let host = host_name();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some((owner_host, pid)) = partial_owner(&name) else {
            continue;
        };
        if owner_host != host || process_alive(pid) {
            continue;
        }
        let path = entry.path();
        if std::fs::remove_file(&path).is_ok() {
            removed.push(StaleFile { path, pid });
        }
    }
    removed.sort_by(|a, b| a.path.cmp(&b.path));
    removed
}

pub fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

fn io_error(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> OutputError {
    let path = path.display().to_string();
    move |cause| OutputError::Io {
        action,
        path,
        cause: plain(cause),
    }
}

/// An output may replace only a regular file (a rename onto `/dev/null`
/// or a folder would destroy it), and none at all without `Replace::Allowed`.
pub fn check_target(path: &Path, replace: Replace) -> Result<(), OutputError> {
    match std::fs::symlink_metadata(path) {
        Err(_) => Ok(()),
        Ok(meta) if !meta.file_type().is_file() => Err(OutputError::NotAFile {
            path: path.display().to_string(),
        }),
        Ok(_) if replace == Replace::Never => Err(OutputError::Exists {
            path: path.display().to_string(),
        }),
        Ok(_) => Ok(()),
    }
}

/// An I/O error without the path tempfile adds to it (a temporary's name
/// means nothing to the user; the message names the real file).
fn plain(e: std::io::Error) -> std::io::Error {
    let text = e.to_string();
    match text.rfind(" at path \"") {
        Some(cut) => std::io::Error::new(e.kind(), text[..cut].to_string()),
        None => e,
    }
}

/// Removes a registered temporary (or lock) when dropped without being kept.
struct Owned(PathBuf);

impl Drop for Owned {
    fn drop(&mut self) {
        unregister(&self.0);
    }
}

/// Create `path` through a temporary file in the same folder: `fill`
/// writes into it, and it is renamed into place only when `fill` succeeds
/// and everything is on disk. With `Replace::Never` the rename refuses to
/// replace a file that appeared meanwhile.
pub fn create_atomically<E: Into<BoxError>>(
    path: &Path,
    replace: Replace,
    fill: impl FnOnce(&mut BufWriter<File>) -> Result<(), E>,
) -> Result<(), OutputError> {
    prepare(path, folder_of(path), replace, fill)?.commit()
}

/// A finished temporary waiting to be renamed to its path: outputs that
/// must appear together are all prepared, then all committed. Dropped
/// without a commit, the temporary is removed.
pub struct Prepared {
    tmp: tempfile::TempPath,
    path: PathBuf,
    replace: Replace,
    _owned: Owned,
}

/// Write `path`'s content into a temporary in `staging` (a folder on the
/// same file system; `path`'s own folder unless that does not exist yet).
pub fn prepare<E: Into<BoxError>>(
    path: &Path,
    staging: &Path,
    replace: Replace,
    fill: impl FnOnce(&mut BufWriter<File>) -> Result<(), E>,
) -> Result<Prepared, OutputError> {
    check_target(path, replace)?;
    let tmp = tempfile::Builder::new()
        .prefix(&format!("{PREFIX}{}-{}-", host_name(), std::process::id()))
        .suffix(SUFFIX)
        .rand_bytes(8)
        .tempfile_in(staging)
        .map_err(io_error("create a temporary file in", staging))?;
    let (file, tmp_path) = tmp.into_parts();
    register(&tmp_path);
    let owned = Owned(tmp_path.to_path_buf());
    // Temporary files are created 0600; a finished output is an ordinary file.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        file.set_permissions(std::fs::Permissions::from_mode(0o644))
            .map_err(io_error("set the permissions of", path))?;
    }
    let mut writer = BufWriter::new(file);
    fill(&mut writer).map_err(|e| OutputError::Fill(e.into()))?;
    let file = writer
        .into_inner()
        .map_err(|e| io_error("write", path)(e.into_error()))?;
    file.sync_all().map_err(io_error("write", path))?;
    Ok(Prepared {
        tmp: tmp_path,
        path: path.to_path_buf(),
        replace,
        _owned: owned,
    })
}

impl Prepared {
    /// Rename the temporary to its path.
    pub fn commit(self) -> Result<(), OutputError> {
        let Prepared {
            tmp, path, replace, ..
        } = self;
        let path = path.as_path();
        hold_for_kill_tests(&tmp);
        match replace {
            Replace::Allowed => tmp
                .persist(path)
                .map_err(|e| io_error("rename the finished file to", path)(e.error))?,
            Replace::Never => tmp.persist_noclobber(path).map_err(|e| {
                if path.exists() {
                    OutputError::AppearedMeanwhile {
                        path: path.display().to_string(),
                    }
                } else {
                    io_error("rename the finished file to", path)(e.error)
                }
            })?,
        }
        Ok(())
    }
}

/// Write `bytes` to `path` through a temporary file renamed when complete.
pub fn write_atomically(path: &Path, replace: Replace, bytes: &[u8]) -> Result<(), OutputError> {
    create_atomically(path, replace, |w| w.write_all(bytes))
}

/// Only in a build with the `test-hooks` feature (the tests' build turns
/// it on): a release binary never reads the variable.
#[cfg(not(feature = "test-hooks"))]
fn hold_for_kill_tests(_tmp: &Path) {}

#[cfg(feature = "test-hooks")]
fn hold_for_kill_tests(tmp: &Path) {
    let Some(flag) = std::env::var_os(HOLD_BEFORE_RENAME) else {
        return;
    };
    let flag = PathBuf::from(flag);
    if std::fs::write(&flag, tmp.display().to_string()).is_err() {
        return;
    }
    // held until the test removes the flag (or kills this process)
    for _ in 0..6000 {
        if !flag.exists() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// A folder held by one process: an exclusive `File::try_lock` on
/// `.elevib.lock`, which holds the owner's pid and host for messages. The
/// kernel releases the lock when its holder dies, however it dies, so no
/// process ever decides that another is dead. Dropped, the lock removes
/// its file while still holding it; a process that opened the old file
/// meanwhile finds, once it holds the lock, that the path names another
/// file, and tries again.
///
/// On NFS, Linux carries the lock (flock, emulated as a whole-file POSIX
/// lock since 2.6.12) to the server: NFSv4 natively, v3 through its lock
/// manager. A mount with `nolock` or `local_lock=flock|all` keeps locks on
/// the client, and two machines could then both hold a folder: give each
/// machine its own shard (`--shard`), whose locks are its own.
#[derive(Debug)]
pub(crate) struct FolderLock {
    path: PathBuf,
    file: Option<std::fs::File>,
    /// The pid of an owner that died holding the lock (its words were
    /// still in the file).
    pub took_over_from: Option<u32>,
}

impl FolderLock {
    /// The folder's lock (`.elevib.lock`).
    pub(crate) fn acquire(dir: &Path) -> Result<Self, OutputError> {
        Self::acquire_named(dir, LOCK_NAME)
    }

    /// A lock of its own name in the folder: shards of one campaign share
    /// its folder and write disjoint files, so each takes its own.
    pub(crate) fn acquire_named(dir: &Path, name: &str) -> Result<Self, OutputError> {
        use std::io::{Read, Seek};
        use std::os::unix::fs::MetadataExt;
        let path = dir.join(name);
        let mine = format!("{} {}\n", std::process::id(), host_name());
        for _ in 0..10 {
            let mut file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(io_error("create", &path))?;
            let mut text = String::new();
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    let _ = file.read_to_string(&mut text);
                    let mut words = text.split_whitespace();
                    return Err(OutputError::Locked {
                        dir: dir.display().to_string(),
                        pid: words.next().and_then(|p| p.parse().ok()).unwrap_or(0),
                        host: words.next().unwrap_or("").to_string(),
                        lock: path.display().to_string(),
                    });
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(io_error("lock", &path)(e)),
            }
            // the previous holder removed the file between our open and lock
            let held = file.metadata().map(|m| (m.dev(), m.ino()));
            let named = std::fs::metadata(&path).map(|m| (m.dev(), m.ino()));
            if held.ok() != named.ok() {
                continue;
            }
            register(&path);
            let _ = file.read_to_string(&mut text);
            // a clean holder removes its file: words left are a dead one's
            let took_over_from = text.split_whitespace().next().and_then(|p| p.parse().ok());
            file.set_len(0)
                .and_then(|()| file.rewind())
                .and_then(|()| file.write_all(mine.as_bytes()))
                .map_err(io_error("write", &path))?;
            return Ok(FolderLock {
                path,
                file: Some(file),
                took_over_from,
            });
        }
        Err(io_error("create", &path)(std::io::Error::other(
            "the lock file keeps being replaced",
        )))
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        // removed while held; closing the file releases the lock
        let _ = std::fs::remove_file(&self.path);
        unregister(&self.path);
        drop(self.file.take());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::FileTypeExt;

    #[test]
    fn partial_names_carry_their_owner() {
        let name = format!("{PREFIX}my_host-1234-AbC123xy{SUFFIX}");
        assert_eq!(partial_owner(&name), Some(("my_host".into(), 1234)));
        assert_eq!(partial_owner(".elevib-sBxDjg.partial"), None);
        assert_eq!(partial_owner("run.mcap"), None);
    }

    #[test]
    fn stale_partials_of_dead_processes_go_live_ones_stay() {
        let dir = tempfile::tempdir().unwrap();
        let host = host_name();
        // pid 0x7FFF_FFF0 is above any pid_max, so never alive
        let dead = dir
            .path()
            .join(format!("{PREFIX}{host}-2147483632-aaaaaaaa{SUFFIX}"));
        let live = dir.path().join(format!(
            "{PREFIX}{host}-{}-bbbbbbbb{SUFFIX}",
            std::process::id()
        ));
        let other_host = dir
            .path()
            .join(format!("{PREFIX}elsewhere-2147483632-cccccccc{SUFFIX}"));
        for f in [&dead, &live, &other_host] {
            std::fs::write(f, b"x").unwrap();
        }
        let removed = remove_stale_partials(dir.path());
        assert_eq!(removed.len(), 1);
        assert_eq!(removed[0].path, dead);
        assert!(!dead.exists() && live.exists() && other_host.exists());
    }

    /// The lock is the kernel's: a second holder is refused with the
    /// first's pid while it lives, the file goes when it is dropped, and
    /// words a dead holder left are reported as taken over.
    #[test]
    fn a_folder_lock_is_exclusive_and_released_with_its_holder() {
        let dir = tempfile::tempdir().unwrap();
        let first = FolderLock::acquire(dir.path()).unwrap();
        assert_eq!(first.took_over_from, None);
        match FolderLock::acquire(dir.path()) {
            Err(OutputError::Locked { pid, .. }) => assert_eq!(pid, std::process::id()),
            other => panic!("{other:?}"),
        }
        drop(first);
        assert!(!dir.path().join(LOCK_NAME).exists());
        // a holder killed with its words in the file: the kernel freed the lock
        std::fs::write(dir.path().join(LOCK_NAME), "2147483632 somewhere\n").unwrap();
        let again = FolderLock::acquire(dir.path()).unwrap();
        assert_eq!(again.took_over_from, Some(2147483632));
    }

    #[test]
    fn no_clobber_unless_allowed() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.txt");
        write_atomically(&p, Replace::Never, b"one").unwrap();
        let e = write_atomically(&p, Replace::Never, b"two").unwrap_err();
        assert!(matches!(e, OutputError::Exists { .. }), "{e}");
        assert_eq!(std::fs::read(&p).unwrap(), b"one");
        write_atomically(&p, Replace::Allowed, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        // a failing fill leaves nothing behind
        let q = dir.path().join("never.txt");
        let e = create_atomically(&q, Replace::Never, |_| Err("no".to_string())).unwrap_err();
        assert_eq!(e.to_string(), "no");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().collect();
        assert_eq!(names.len(), 1, "only out.txt remains");
        // never onto a device or a folder, even when allowed to replace
        for target in [Path::new("/dev/null"), dir.path()] {
            let e = write_atomically(target, Replace::Allowed, b"x").unwrap_err();
            assert!(matches!(e, OutputError::NotAFile { .. }), "{e}");
        }
        assert!(
            std::fs::metadata("/dev/null")
                .unwrap()
                .file_type()
                .is_char_device()
        );
        // an error names the real file, never the temporary
        let e = write_atomically(&dir.path().join("no/such/dir/f"), Replace::Never, b"x")
            .unwrap_err()
            .to_string();
        assert!(!e.contains(".partial"), "{e}");
    }
}
