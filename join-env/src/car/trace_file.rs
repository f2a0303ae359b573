//! Trace files of the car's controller (the format is `controller::trace`'s): a growing
//! buffer that a [`crate::car::CarRun`] fills; it is written out whole with
//! [`crate::write_atomic`].

use controller::trace::{encode_record, file_header, Record, MAX_FRAME_LEN, POLICY_NAME_LEN};

/// A trace being recorded: the file header, the policy's name, then records.
#[derive(Debug, Clone)]
pub struct TraceBuffer {
    bytes: Vec<u8>,
    policy: heapless::String<POLICY_NAME_LEN>,
}

impl TraceBuffer {
    /// An empty trace of `policy` (its name is cut to the format's
    /// [`POLICY_NAME_LEN`] bytes at a character boundary).
    pub fn new(policy: &str) -> TraceBuffer {
        let mut name = heapless::String::new();
        for c in policy.chars() {
            if name.push(c).is_err() {
                break;
            }
        }
        let mut trace = TraceBuffer {
            bytes: Vec::new(),
            policy: name,
        };
        trace.restart();
        trace
    }

    fn restart(&mut self) {
        self.bytes.clear();
        self.bytes.extend_from_slice(&file_header());
        self.push(&Record::Policy(self.policy.clone()));
    }

    /// Appends one record.
    pub fn push(&mut self, record: &Record) {
        let mut frame = [0u8; MAX_FRAME_LEN];
        match encode_record(record, &mut frame) {
            Ok(n) => self
                .bytes
                .extend_from_slice(frame.get(..n).unwrap_or_default()),
            // Every record of the format fits its frame; a bug if not, not worth a crash.
            Err(e) => tracing::error!(error = %e, ?record, "a trace record was left out"),
        }
    }

    /// The trace so far, as a file's bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// Hands the trace so far over and starts an empty one of the same policy.
    pub fn take(&mut self) -> Vec<u8> {
        let bytes = std::mem::take(&mut self.bytes);
        self.restart();
        bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::trace::TraceReader;
    use controller::Message;

    #[test]
    fn a_buffer_is_a_trace_and_starts_again_when_taken() {
        let mut t = TraceBuffer::new(&"p".repeat(200));
        t.push(&Record::Message(Message::CancelJoin { time_ms: 7 }));
        let bytes = t.take();
        let records: Vec<_> = TraceReader::new(&bytes).unwrap().collect();
        assert_eq!(records.len(), 2);
        let Ok(Record::Policy(name)) = &records[0] else {
            panic!("{records:?}")
        };
        assert_eq!(name.len(), POLICY_NAME_LEN);
        assert_eq!(
            records[1],
            Ok(Record::Message(Message::CancelJoin { time_ms: 7 }))
        );
        // Taken: only the header and the policy again.
        assert_eq!(TraceReader::new(t.bytes()).unwrap().count(), 1);

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.pjt");
        crate::write_atomic(&path, &bytes).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), bytes);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
