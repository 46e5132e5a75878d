//! A rosbag2 folder's SQLite storage (`.db3`, ROS 2 before Iron): a plain SQLite database of
//! `topics` and `messages`, read with `rusqlite` (SQLite compiled in).

use std::collections::BTreeMap;
use std::path::Path;

use super::{Encoding, Format, RecordingError, Topic, TopicVisit};

/// SQLite storage: its topics and counts from two queries, its messages in file order.
pub(super) struct Sqlite;

impl Format for Sqlite {
    fn list(
        &self,
        file: &Path,
        topics: &mut BTreeMap<String, Topic>,
    ) -> Result<(), RecordingError> {
        for t in sqlite_topics(file)? {
            let e = topics.entry(t.name.clone()).or_insert_with(|| Topic {
                count: 0,
                ..t.clone()
            });
            if e.count == 0 {
                e.first_ns = t.first_ns;
                e.last_ns = t.last_ns;
            } else if t.count > 0 {
                e.first_ns = e.first_ns.min(t.first_ns);
                e.last_ns = e.last_ns.max(t.last_ns);
            }
            e.count += t.count;
        }
        Ok(())
    }

    fn read(
        &self,
        file: &Path,
        known: &[Topic],
        wanted: &[&str],
        each: &mut TopicVisit,
    ) -> Result<(), RecordingError> {
        read_sqlite(file, known, wanted, each)
    }
}

fn sqlite_error(path: &Path, e: rusqlite::Error) -> RecordingError {
    RecordingError::Container {
        path: path.into(),
        why: format!("rosbag2 SQLite storage: {e}"),
    }
}

fn open_sqlite(path: &Path) -> Result<rusqlite::Connection, RecordingError> {
    rusqlite::Connection::open_with_flags(
        path,
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|e| sqlite_error(path, e))
}

fn sqlite_topics(path: &Path) -> Result<Vec<Topic>, RecordingError> {
    let db = open_sqlite(path)?;
    let mut stats: BTreeMap<i64, (u64, u64, u64)> = BTreeMap::new();
    let mut q = db
        .prepare("SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id")
        .map_err(|e| sqlite_error(path, e))?;
    let rows = q
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, i64>(1)?,
                r.get::<_, i64>(2)?,
                r.get::<_, i64>(3)?,
            ))
        })
        .map_err(|e| sqlite_error(path, e))?;
    for row in rows {
        let (id, n, lo, hi) = row.map_err(|e| sqlite_error(path, e))?;
        stats.insert(id, (n.max(0) as u64, lo.max(0) as u64, hi.max(0) as u64));
    }
    let mut q = db
        .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
        .map_err(|e| sqlite_error(path, e))?;
    let rows = q
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
                r.get::<_, String>(3)?,
            ))
        })
        .map_err(|e| sqlite_error(path, e))?;
    let mut out = Vec::new();
    for row in rows {
        let (id, name, ty, format) = row.map_err(|e| sqlite_error(path, e))?;
        let (count, first_ns, last_ns) = stats.get(&id).copied().unwrap_or((0, 0, 0));
        out.push(Topic {
            name,
            message_type: ty,
            encoding: Encoding::from_mcap(&format),
            count,
            first_ns,
            last_ns,
        });
    }
    Ok(out)
}

fn read_sqlite(
    path: &Path,
    topics: &[Topic],
    wanted: &[&str],
    each: &mut TopicVisit,
) -> Result<(), RecordingError> {
    let db = open_sqlite(path)?;
    let mut names: BTreeMap<i64, String> = BTreeMap::new();
    {
        let mut q = db
            .prepare("SELECT id, name FROM topics")
            .map_err(|e| sqlite_error(path, e))?;
        let rows = q
            .query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?)))
            .map_err(|e| sqlite_error(path, e))?;
        for row in rows {
            let (id, name) = row.map_err(|e| sqlite_error(path, e))?;
            if wanted.contains(&name.as_str()) && topics.iter().any(|t| t.name == name) {
                names.insert(id, name);
            }
        }
    }
    let mut q = db
        .prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
        .map_err(|e| sqlite_error(path, e))?;
    let mut rows = q.query([]).map_err(|e| sqlite_error(path, e))?;
    while let Some(row) = rows.next().map_err(|e| sqlite_error(path, e))? {
        let id: i64 = row.get(0).map_err(|e| sqlite_error(path, e))?;
        let Some(name) = names.get(&id) else { continue };
        let t: i64 = row.get(1).map_err(|e| sqlite_error(path, e))?;
        let data = row.get_ref(2).map_err(|e| sqlite_error(path, e))?;
        let bytes = data.as_blob().map_err(|e| sqlite_error(path, e.into()))?;
        each(name, t.max(0) as u64, bytes)?;
    }
    Ok(())
}
