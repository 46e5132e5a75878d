//! COLD sequence folders as a container: recognised by their `localization/places.lst`, with no
//! topics, since their frames are files (JPEGs named with the laser pose), not messages.
//! [`crate::source::ingest`] sends them to the COLD folders' own reader ([`crate::ingest`]).

use std::collections::BTreeMap;
use std::path::Path;

use super::{Format, RecordingError, Topic, TopicVisit};

pub(super) struct ColdFolder;

impl Format for ColdFolder {
    fn list(&self, _: &Path, _: &mut BTreeMap<String, Topic>) -> Result<(), RecordingError> {
        Ok(())
    }
    fn read(
        &self,
        _: &Path,
        _: &[Topic],
        _: &[&str],
        _: &mut TopicVisit,
    ) -> Result<(), RecordingError> {
        Ok(())
    }
}
