//! The FMUs' log messages.
//!
//! Every FMU instance gets the harness's own logger callback (in the
//! private module `fmu::raw`), which records each message here with the
//! instance it came from. When an FMU call fails, the harness quotes the
//! messages the instance logged during that call ([`mark`],
//! [`summary_since`]). The buffer keeps the last [`CAPACITY`] messages, so a
//! chatty FMU cannot grow memory on a long run.

use std::collections::VecDeque;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use fmu_export::fmi2::Status;

/// How many messages are kept.
pub const CAPACITY: usize = 10_000;

/// One message of an FMU.
#[derive(Debug, Clone, PartialEq)]
pub struct FmuMessage {
    /// Position in the process-wide sequence of messages.
    pub seq: u64,
    /// The instance (the harness's name for it).
    pub instance: String,
    /// The status the FMU gave, `None` for a value outside FMI 2.0's six.
    pub status: Option<Status>,
    /// The log category (empty if the FMU passed NULL).
    pub category: String,
    /// The text, printf-formatted.
    pub message: String,
}

static BUFFER: Mutex<VecDeque<FmuMessage>> = Mutex::new(VecDeque::new());
static SEQ: AtomicU64 = AtomicU64::new(0);
/// 0: echo nothing; k > 0: echo messages with status ≥ k − 1 to stderr.
static ECHO: AtomicUsize = AtomicUsize::new(0);

/// Records one message (called by the logger callback).
pub fn record(instance: String, status: Option<Status>, category: String, message: String) {
    let seq = SEQ.fetch_add(1, Ordering::SeqCst) + 1;
    let echo = ECHO.load(Ordering::Relaxed);
    if echo != 0 && status.is_none_or(|s| s as usize + 1 >= echo) {
        let s = status.map_or("invalid status", Status::name);
        eprintln!("[{instance} {s} {category}] {message}");
    }
    let mut buf = BUFFER.lock().unwrap_or_else(|e| e.into_inner());
    if buf.len() == CAPACITY {
        buf.pop_front();
    }
    buf.push_back(FmuMessage {
        seq,
        instance,
        status,
        category,
        message,
    });
}

/// Echo FMU messages with at least `status` to stderr (`None`: none).
pub fn set_echo(status: Option<Status>) {
    ECHO.store(status.map_or(0, |s| s as usize + 1), Ordering::Relaxed);
}

/// The sequence number of the latest message; pass it to
/// [`messages_since`] to get what came after.
pub fn mark() -> u64 {
    SEQ.load(Ordering::SeqCst)
}

/// The messages of `instance` after `mark`, oldest first.
pub fn messages_since(instance: &str, mark: u64) -> Vec<FmuMessage> {
    let buf = BUFFER.lock().unwrap_or_else(|e| e.into_inner());
    buf.iter()
        .filter(|m| m.seq > mark && m.instance == instance)
        .cloned()
        .collect()
}

/// The messages of `instance` after `mark` as one line for a report: "the
/// FMU logged: …", or that it logged nothing.
pub fn summary_since(instance: &str, mark: u64) -> String {
    let msgs = messages_since(instance, mark);
    if msgs.is_empty() {
        "the FMU logged no message".to_owned()
    } else {
        let text: Vec<_> = msgs.iter().map(|m| m.message.trim().to_owned()).collect();
        format!("the FMU logged: {}", text.join(" | "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_kept_per_instance_and_in_order() {
        let m = mark();
        record(
            "unit-a".into(),
            Some(Status::fmi2Error),
            "logStatusError".into(),
            "first".into(),
        );
        record(
            "unit-b".into(),
            Some(Status::fmi2OK),
            String::new(),
            "other instance".into(),
        );
        record("unit-a".into(), None, String::new(), "second".into());
        let got: Vec<_> = messages_since("unit-a", m).into_iter().map(|m| m.message).collect();
        assert_eq!(got, ["first", "second"]);
        assert_eq!(summary_since("unit-a", m), "the FMU logged: first | second");
        assert_eq!(summary_since("unit-c", m), "the FMU logged no message");
        assert_eq!(messages_since("unit-a", mark()), []);
    }
}
