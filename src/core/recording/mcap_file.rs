//! One MCAP file, or a rosbag2 folder's MCAP storage, read with the `mcap` crate (memory-mapped).

use std::collections::BTreeMap;
use std::path::Path;

use super::{map_file, note, Encoding, Format, RecordingError, Topic, TopicVisit};

/// MCAP storage: channels from the summary where there is one, else from the messages.
pub(super) struct McapFile;

impl Format for McapFile {
    fn list(
        &self,
        file: &Path,
        topics: &mut BTreeMap<String, Topic>,
    ) -> Result<(), RecordingError> {
        for (topic, ty, enc) in mcap_channels(file)? {
            note(topics, &topic, &ty, enc, None);
        }
        read_mcap(file, &mut |ch, t, _| {
            let ty = ch.schema.as_ref().map_or("", |s| s.name.as_str());
            note(
                topics,
                &ch.topic,
                ty,
                Encoding::from_mcap(&ch.message_encoding),
                Some(t),
            );
            Ok(())
        })
    }

    fn read(
        &self,
        file: &Path,
        _known: &[Topic],
        _wanted: &[&str],
        each: &mut TopicVisit,
    ) -> Result<(), RecordingError> {
        read_mcap(file, &mut |ch, t, d| each(&ch.topic, t, d))
    }
}

/// The channels an MCAP file declares in its summary (empty when it has none).
fn mcap_channels(path: &Path) -> Result<Vec<(String, String, Encoding)>, RecordingError> {
    let map = map_file(path)?;
    let summary = mcap::Summary::read(&map).ok().flatten();
    Ok(summary
        .map(|s| {
            s.channels
                .values()
                .map(|c| {
                    (
                        c.topic.clone(),
                        c.schema.as_ref().map_or(String::new(), |s| s.name.clone()),
                        Encoding::from_mcap(&c.message_encoding),
                    )
                })
                .collect()
        })
        .unwrap_or_default())
}

/// Called with each message of a file: its channel, log time and bytes.
type McapVisit<'a> = dyn FnMut(&mcap::Channel, u64, &[u8]) -> Result<(), RecordingError> + 'a;

fn read_mcap(path: &Path, each: &mut McapVisit) -> Result<(), RecordingError> {
    let map = map_file(path)?;
    let stream = mcap::MessageStream::new(&map).map_err(|e| RecordingError::Container {
        path: path.into(),
        why: format!("not a readable MCAP file: {e}"),
    })?;
    for (n, m) in stream.enumerate() {
        let m = m.map_err(|e| RecordingError::Container {
            path: path.into(),
            why: format!(
                "after message {n}: {e}{}",
                if matches!(
                    e,
                    mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc
                ) {
                    " (the file is truncated)"
                } else {
                    ""
                }
            ),
        })?;
        each(&m.channel, m.log_time, &m.data)?;
    }
    Ok(())
}
