//! What a run's buffers will hold at their fullest, checked against the machine's memory
//! before training starts: a replay or rollout sized beyond RAM is refused with the key that
//! sizes it, instead of growing until the process is killed hours in.

use super::AlgoError;

/// Bytes of a step record's bookkeeping beyond its numbers (the vectors' headers and heap
/// chunks), per env step; an estimate, rounded up.
pub const RECORD_OVERHEAD: usize = 640;

/// The machine's memory in bytes (`MemTotal` of `/proc/meminfo`); None where it cannot be read.
pub fn total_ram() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    mem_total(&text)
}

/// `MemTotal` of a `/proc/meminfo` text, in bytes.
pub fn mem_total(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

fn human(bytes: f64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = bytes;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    format!("{v:.1} {}", units[u])
}

/// Refuses `count` items of `bytes_each` bytes (`what`, sized by config key `key`) when they
/// would need more than `ram` bytes; passes when `ram` is unknown.
pub fn check_within(
    key: &str,
    what: &str,
    count: usize,
    bytes_each: usize,
    ram: Option<u64>,
) -> Result<(), AlgoError> {
    let Some(ram) = ram else {
        return Ok(());
    };
    let need = count as f64 * bytes_each as f64;
    if need > ram as f64 {
        return Err(AlgoError::config(
            key,
            format!(
                "{count} {what} of about {} each need about {} at the buffer's fullest, more \
                 than this machine's {} of memory (MemTotal): lower {key}",
                human(bytes_each as f64),
                human(need),
                human(ram as f64)
            ),
        ));
    }
    Ok(())
}

/// [`check_within`] this machine's memory.
pub fn check(key: &str, what: &str, count: usize, bytes_each: usize) -> Result<(), AlgoError> {
    check_within(key, what, count, bytes_each, total_ram())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mem_total_is_read_in_bytes() {
        let text = "MemTotal:       24567892 kB\nMemFree:  1 kB\n";
        assert_eq!(mem_total(text), Some(24_567_892 * 1024));
        assert_eq!(mem_total("nothing"), None);
    }

    #[test]
    fn a_buffer_beyond_memory_is_refused_with_its_key() {
        let ram = Some(8u64 << 30);
        assert!(check_within("buffer", "agent transitions", 1_000_000, 1000, ram).is_ok());
        let e = check_within("buffer", "agent transitions", 1 << 40, 1000, ram)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("buffer") && e.contains("8.0 GiB") && e.contains("lower buffer"),
            "{e}"
        );
        // unknown memory: nothing to check against
        assert!(check_within("buffer", "x", usize::MAX, 1000, None).is_ok());
        // the real machine has some memory, and a modest buffer fits it
        assert!(total_ram().is_some_and(|r| r > 1 << 20));
        assert!(check("buffer", "agent transitions", 1000, 1000).is_ok());
    }
}
