//! Small helpers shared by commands: atomic file writes, CSV parsing, shard ranges, and an
//! ordered parallel map (`par_map`).

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};

/// Write `bytes` to `path` atomically: a temporary file in the same directory, renamed over
/// `path` only once it is complete, so a failure never leaves a half-written file under the
/// final name.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| Error::param("output", format!("{} is not a file name", path.display())))?;
    let tmp = dir.join(format!(
        ".{}.partial-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        f.write_all(bytes).map_err(|e| Error::io(&tmp, e))?;
        f.sync_all().map_err(|e| Error::io(&tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// A parsed CSV table: header names and numeric rows.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// Column names from the header line.
    pub columns: Vec<String>,
    /// Rows of numbers (every row has `columns.len()` values).
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Read a CSV file of numbers with a header line (`#` lines and blank lines skipped).
    pub fn read(path: &Path) -> Result<Table> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let mut lines = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'));
        let header = lines
            .next()
            .ok_or_else(|| Error::input(path, "empty CSV: expected a header line"))?;
        let columns: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
        let mut rows = Vec::new();
        for (i, l) in lines.enumerate() {
            let row: Vec<f64> = l
                .split(',')
                .map(|s| s.trim().parse::<f64>())
                .collect::<std::result::Result<_, _>>()
                .map_err(|_| {
                    Error::input(path, format!("line {}: not a row of numbers: {l:?}", i + 2))
                })?;
            if row.len() != columns.len() {
                return Err(Error::input(
                    path,
                    format!(
                        "line {}: {} values for {} columns",
                        i + 2,
                        row.len(),
                        columns.len()
                    ),
                ));
            }
            rows.push(row);
        }
        Ok(Table { columns, rows })
    }

    /// The values of column `name`, if present.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let i = self.columns.iter().position(|c| c == name)?;
        Some(self.rows.iter().map(|r| r[i]).collect())
    }
}

/// Split `frames` frames into `tasks` contiguous ranges whose lengths differ by at most one.
pub fn shard_ranges(frames: usize, tasks: usize) -> Result<Vec<std::ops::Range<usize>>> {
    if tasks == 0 || tasks > frames {
        return Err(Error::param(
            "tasks",
            format!("need 1..={frames} tasks for {frames} frames, got {tasks}"),
        ));
    }
    let base = frames / tasks;
    let extra = frames % tasks;
    let mut start = 0;
    Ok((0..tasks)
        .map(|k| {
            let len = base + usize::from(k < extra);
            let r = start..start + len;
            start += len;
            r
        })
        .collect())
}

/// `f(0), …, f(n − 1)` in order, computed side by side on up to one thread per core (the
/// caller's thread among them; scoped threads, no pool). Where no thread can be started the
/// caller computes them all. A panic in `f` is resumed on the caller's thread.
pub fn par_map<T: Send>(n: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let threads = std::thread::available_parallelism()
        .map_or(1, |t| t.get())
        .min(n);
    if threads <= 1 {
        return (0..n).map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let work = || {
        let mut got = Vec::new();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            if i >= n {
                return got;
            }
            got.push((i, f(i)));
        }
    };
    let mut out: Vec<Option<T>> = (0..n).map(|_| None).collect();
    std::thread::scope(|s| {
        let helpers: Vec<_> = (1..threads)
            .filter_map(|_| std::thread::Builder::new().spawn_scoped(s, work).ok())
            .collect();
        let mut done = work();
        for h in helpers {
            done.extend(h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)));
        }
        for (i, v) in done {
            out[i] = Some(v);
        }
    });
    out.into_iter()
        .map(|v| v.expect("every index is computed"))
        .collect()
}

/// A comma-separated list of values (none when `None`), each parsed.
pub fn parse_list<T: std::str::FromStr<Err = Error>>(list: Option<&str>) -> Result<Vec<T>> {
    list.map(|l| l.split(',').map(|x| x.trim().parse()).collect())
        .unwrap_or(Ok(Vec::new()))
}

/// The ranges of a job array (`shard`): `tasks` tasks (or the job array's task count, e.g.
/// Slurm's `SLURM_ARRAY_TASK_COUNT`, which the caller reads and passes as `array_count`), and
/// only task `task`'s (or `array_task`'s, e.g. `SLURM_ARRAY_TASK_ID`) when one is given.
pub fn shard_task(
    frames: usize,
    tasks: Option<usize>,
    task: Option<usize>,
    array_count: Option<usize>,
    array_task: Option<usize>,
) -> Result<Vec<(usize, std::ops::Range<usize>)>> {
    let tasks = tasks
        .or(array_count)
        .ok_or_else(|| Error::param("tasks", "give --tasks N (or run inside a Slurm job array)"))?;
    let ranges = shard_ranges(frames, tasks)?;
    match task.or(array_task) {
        Some(k) => {
            let r = ranges
                .get(k)
                .ok_or_else(|| Error::param("task", format!("task {k} is outside 0..{tasks}")))?;
            Ok(vec![(k, r.clone())])
        }
        None => Ok(ranges.into_iter().enumerate().collect()),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn par_map_keeps_order_and_every_item() {
        let v = super::par_map(1000, |i| i * i);
        assert_eq!(v, (0..1000).map(|i| i * i).collect::<Vec<_>>());
        assert!(super::par_map(0, |i| i).is_empty());
        assert_eq!(super::par_map(1, |i| i + 7), vec![7]);
    }

    #[test]
    fn shard_task_takes_the_array_values_and_the_flags_first() {
        let all = super::shard_task(10, None, None, Some(3), None).unwrap();
        assert_eq!(all.len(), 3);
        assert_eq!(
            super::shard_task(10, Some(2), None, Some(3), Some(1)).unwrap(),
            vec![(1, 5..10)]
        );
        assert!(super::shard_task(10, None, None, None, None).is_err());
        assert!(super::shard_task(10, Some(2), Some(2), None, None).is_err());
    }

    #[test]
    fn shards_cover_every_frame_once() {
        let r = super::shard_ranges(10, 3).unwrap();
        assert_eq!(r, vec![0..4, 4..7, 7..10]);
        assert!(super::shard_ranges(2, 3).is_err());
        assert!(super::shard_ranges(5, 0).is_err());
    }
}
