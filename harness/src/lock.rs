//! One writer per output directory: an advisory lock (`flock`, through the `fs4` crate) on
//! `DIR/<experiment>/.ctbench.lock`, held for the whole sweep.
//!
//! - An unsharded sweep takes the lock exclusively: a second writer fails at once, with one
//!   line naming the directory and the holder's pid (written into the lock file).
//! - A shard `I/N` takes it shared, and `.ctbench-shard-I-of-N.lock` exclusively: shards write
//!   disjoint runs and their own Parquet tables, so they may run side by side (a Slurm job
//!   array on a shared file system), but not beside an unsharded sweep or the same shard.
//!
//! The operating system releases the lock when its holder exits, however it exits, so
//! `--resume` after a crash or a kill needs no clean-up. (On a network file system `flock` is
//! only as good as the file system's lock support.)

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use fs4::{FileExt, TryLockError};

/// The lock of an output directory; released when dropped (or when the process ends).
pub struct OutputLock {
    files: Vec<(File, bool)>,
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        for (file, wrote_pid) in &self.files {
            if *wrote_pid {
                // A holder that is gone leaves no pid behind.
                let _ = file.set_len(0);
            }
            let _ = FileExt::unlock(file);
        }
    }
}

fn open(path: &Path) -> Result<File> {
    OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .with_context(|| format!("opening the lock file {}", path.display()))
}

/// Who holds a lock file, as written by its holder.
fn holder(path: &Path) -> String {
    let mut text = String::new();
    let _ = File::open(path).and_then(|mut f| f.read_to_string(&mut text));
    match text.trim() {
        "" => "held by sharded runs".to_string(),
        pid => format!("held by {pid}"),
    }
}

fn write_pid(file: &mut File, path: &Path) -> Result<()> {
    file.set_len(0)
        .and_then(|()| file.rewind())
        .and_then(|()| writeln!(file, "pid {}", std::process::id()))
        .with_context(|| format!("writing {}", path.display()))
}

/// `locked` when another process holds the lock; other errors name the file.
fn try_lock(file: &File, path: &Path, shared: bool) -> Result<bool> {
    let r = if shared {
        FileExt::try_lock_shared(file)
    } else {
        FileExt::try_lock(file)
    };
    match r {
        Ok(()) => Ok(true),
        Err(TryLockError::WouldBlock) => Ok(false),
        Err(TryLockError::Error(e)) => {
            Err(e).with_context(|| format!("locking {}", path.display()))
        }
    }
}

fn busy(dir: &Path, lock: &Path) -> anyhow::Error {
    anyhow::anyhow!(
        "{}: another ctbench run is writing this output directory ({}, lock {}); wait for it, or choose another --out",
        dir.display(),
        holder(lock),
        lock.display()
    )
}

/// Locks `dir` (created if needed) for one writer, or for shard `(i, n)`.
pub fn lock_output(dir: &Path, shard: Option<(usize, usize)>) -> Result<OutputLock> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let main: PathBuf = dir.join(".ctbench.lock");
    let mut file = open(&main)?;
    let mut lock = OutputLock { files: Vec::new() };
    match shard {
        None => {
            if !try_lock(&file, &main, false)? {
                return Err(busy(dir, &main));
            }
            write_pid(&mut file, &main)?;
            lock.files.push((file, true));
        }
        Some((i, n)) => {
            if !try_lock(&file, &main, true)? {
                return Err(busy(dir, &main));
            }
            // No exclusive holder exists now: clear a pid a killed one may have left.
            let _ = file.set_len(0);
            lock.files.push((file, false));
            let path = dir.join(format!(".ctbench-shard-{i}-of-{n}.lock"));
            let mut shard_file = open(&path)?;
            if !try_lock(&shard_file, &path, false)? {
                bail!(busy(dir, &path));
            }
            write_pid(&mut shard_file, &path)?;
            lock.files.push((shard_file, true));
        }
    }
    Ok(lock)
}
