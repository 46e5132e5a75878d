//! ROS 1 `.bag` files (chunked, bz2 or lz4), read with the `rosbag` crate.

use std::collections::BTreeMap;
use std::path::Path;

use super::{map_file, note, Encoding, Format, RecordingError, Topic, TopicVisit};

/// A ROS 1 bag: connections from its index, messages chunk by chunk.
pub(super) struct Ros1;

impl Format for Ros1 {
    fn list(
        &self,
        file: &Path,
        topics: &mut BTreeMap<String, Topic>,
    ) -> Result<(), RecordingError> {
        let connections = ros1_connections(file)?;
        for (topic, ty) in connections.values() {
            note(topics, topic, ty, Encoding::Ros1, None);
        }
        let types: BTreeMap<&str, &str> = connections
            .values()
            .map(|(n, ty)| (n.as_str(), ty.as_str()))
            .collect();
        read_ros1(file, &mut |topic, t, _| {
            let ty = types.get(topic).copied().unwrap_or("");
            note(topics, topic, ty, Encoding::Ros1, Some(t));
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
        read_ros1(file, each)
    }
}

fn ros1_error(path: &Path, what: &str, e: impl std::fmt::Display) -> RecordingError {
    RecordingError::Container {
        path: path.into(),
        why: format!("ROS 1 bag: {what}: {e}"),
    }
}

fn open_ros1(path: &Path) -> Result<rosbag::RosBag, RecordingError> {
    check_ros1_index(path)?;
    rosbag::RosBag::new(path).map_err(|e| ros1_error(path, "cannot open", e))
}

/// The rosbag crate slices the file at the header's `index_pos` without checking it, and panics
/// on a truncated bag: read that field first (the bag header record: a u32 length, then
/// `len name=value` fields).
fn check_ros1_index(path: &Path) -> Result<(), RecordingError> {
    let map = map_file(path)?;
    let magic = b"#ROSBAG V2.0\n";
    let bad = |why: String| ros1_error(path, "bag header", why);
    let body = map
        .get(magic.len()..)
        .ok_or_else(|| bad("the file ends inside the version line".into()))?;
    let u32_at = |b: &[u8], at: usize| {
        b.get(at..at + 4)
            .map(|x| u32::from_le_bytes([x[0], x[1], x[2], x[3]]) as usize)
    };
    let header_len = u32_at(body, 0).ok_or_else(|| bad("the file ends inside it".into()))?;
    let header = body
        .get(4..4 + header_len)
        .ok_or_else(|| bad("the file ends inside it".into()))?;
    let mut at = 0;
    let mut index_pos = None;
    while at < header.len() {
        let n = u32_at(header, at).ok_or_else(|| bad("a field runs past the header".into()))?;
        let field = header
            .get(at + 4..at + 4 + n)
            .ok_or_else(|| bad("a field runs past the header".into()))?;
        if let Some(v) = field.strip_prefix(b"index_pos=") {
            if v.len() == 8 {
                let mut b = [0u8; 8];
                b.copy_from_slice(v);
                index_pos = Some(u64::from_le_bytes(b));
            }
        }
        at += 4 + n;
    }
    let index_pos = index_pos.ok_or_else(|| bad("no index_pos field".into()))?;
    let len = map.len() as u64;
    if index_pos == 0 {
        return Err(bad(
            "its index position is 0: the bag was not closed (reindex it with `rosbag reindex`)"
                .into(),
        ));
    }
    if index_pos >= len {
        return Err(bad(format!(
            "its index starts at byte {index_pos} but the file has {len} bytes: the bag is truncated (`rosbag reindex` may recover it)"
        )));
    }
    Ok(())
}

/// Connection id -> (topic, type).
fn ros1_connections(path: &Path) -> Result<BTreeMap<u32, (String, String)>, RecordingError> {
    let bag = open_ros1(path)?;
    let mut out = BTreeMap::new();
    for record in bag.index_records() {
        if let rosbag::IndexRecord::Connection(c) = record.map_err(|e| {
            ros1_error(
                path,
                "index section (the bag may be truncated or still open)",
                e,
            )
        })? {
            out.insert(c.id, (c.topic.to_string(), c.tp.to_string()));
        }
    }
    Ok(out)
}

fn read_ros1(path: &Path, each: &mut TopicVisit) -> Result<(), RecordingError> {
    let bag = open_ros1(path)?;
    let mut topics: BTreeMap<u32, String> = BTreeMap::new();
    let mut chunk_number = 0usize;
    for record in bag.chunk_records() {
        let record = record.map_err(|e| ros1_error(path, &format!("chunk {chunk_number}"), e))?;
        let rosbag::ChunkRecord::Chunk(chunk) = record else {
            continue;
        };
        for m in chunk.messages() {
            match m.map_err(|e| ros1_error(path, &format!("chunk {chunk_number}"), e))? {
                rosbag::MessageRecord::Connection(c) => {
                    topics.insert(c.id, c.topic.to_string());
                }
                rosbag::MessageRecord::MessageData(d) => {
                    let topic = topics.get(&d.conn_id).ok_or_else(|| {
                        ros1_error(
                            path,
                            &format!("chunk {chunk_number}"),
                            format!(
                                "message on connection {} before its connection record",
                                d.conn_id
                            ),
                        )
                    })?;
                    each(topic, d.time, d.data)?;
                }
            }
        }
        chunk_number += 1;
    }
    Ok(())
}
