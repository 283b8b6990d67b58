//! Where a log or a grid came from, typed: the one record of provenance that travels from a simulated
//! case's MCAP metadata into its grid file and on into a place library, read and written here only.
//!
//! In a grid file the fields stand beside the grid's own (`world`, `place`, `start_in_world`, ...), as
//! they always have; in an MCAP metadata record each field is one entry, strings as they are and other
//! values as JSON. Fields this version does not know are kept as they were (`other`).

use crate::error::{LogError, Result};
use crate::geom::Pose2;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::collections::BTreeMap;

/// The provenance version this crate writes and the newest it reads.
pub const PROVENANCE_VERSION: u32 = 1;

/// Provenance of a sensor log or a grid. Every field is optional: a grid from a real robot's log has
/// no world and no ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Provenance {
    /// Version of this record ([`PROVENANCE_VERSION`]; files from before it was written read as 1).
    pub provenance_version: u32,
    /// World the case was simulated in.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub world: Option<String>,
    /// Place the case was sensed in (the label).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub place: Option<String>,
    /// Index of the case within its place.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub case_index: Option<u64>,
    /// Seed the case was simulated from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Ground truth: the case's start pose in the world frame (the origin of the grid's frame).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_in_world: Option<Pose2>,
    /// The simulator's configuration, as the simulator serialises it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub config: Option<Value>,
    /// The sensor log a grid was built from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub source_log: Option<String>,
    /// The grid file a library entry was read from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub source_grid: Option<String>,
    /// Scans fused into the grid.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scans: Option<u64>,
    /// Stamp of the grid's first scan, nanoseconds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_scan_stamp_ns: Option<u64>,
    /// The frame a grid from a recorded log was built in (`odom` or `map`; a simulated case's is `odom`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fixed_frame: Option<String>,
    /// Where the grid's frame (its first scan's position, the fixed frame's heading) lies in the fixed
    /// frame; absent for a simulated case, whose grid frame is `odom` itself.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_in_fixed: Option<Pose2>,
    /// The file an imported log was converted from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    /// That file's format (`carmen`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub source_format: Option<String>,
    /// The range an imported log's readings were capped at, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_range_m: Option<f64>,
    /// Fields this version does not know, kept as they were.
    #[serde(flatten)]
    pub other: BTreeMap<String, Value>,
}

/// Keys of the metadata record that are strings, stored as they are rather than as JSON.
const STRING_KEYS: [&str; 7] =
    ["world", "place", "source_log", "source_grid", "fixed_frame", "source", "source_format"];
/// Keys that belong to a format's own header, never to provenance.
const RESERVED_KEYS: [&str; 2] = ["format", "version"];

impl Default for Provenance {
    /// Nothing known, at the current version (also what a file from before the version reads as).
    fn default() -> Self {
        Self {
            provenance_version: PROVENANCE_VERSION,
            world: None,
            place: None,
            case_index: None,
            seed: None,
            start_in_world: None,
            config: None,
            source_log: None,
            source_grid: None,
            scans: None,
            first_scan_stamp_ns: None,
            fixed_frame: None,
            start_in_fixed: None,
            source: None,
            source_format: None,
            max_range_m: None,
            other: BTreeMap::new(),
        }
    }
}

fn bad(reason: String) -> LogError {
    LogError::Provenance(reason)
}

impl Provenance {
    /// An empty provenance of the current version.
    pub fn new() -> Self {
        Self::default()
    }

    /// From the fields of a JSON object (a grid file's extra fields): known fields typed, others kept.
    pub fn from_json_map(map: Map<String, Value>) -> Result<Self> {
        let p: Provenance = serde_json::from_value(Value::Object(map)).map_err(|e| bad(e.to_string()))?;
        if p.provenance_version > PROVENANCE_VERSION {
            return Err(bad(format!(
                "provenance version {} is newer than this placelearn reads ({PROVENANCE_VERSION})",
                p.provenance_version
            )));
        }
        Ok(p)
    }

    /// The fields as a JSON object (what a grid file carries beside the grid).
    pub fn to_json_map(&self) -> Map<String, Value> {
        match serde_json::to_value(self) {
            Ok(Value::Object(m)) => m,
            // A struct of options, strings, numbers and JSON values serialises to an object.
            _ => Map::new(),
        }
    }

    /// From JSON text (a library entry); empty text is an empty provenance.
    pub fn from_json_text(text: &str) -> Result<Self> {
        if text.trim().is_empty() {
            return Ok(Self::new());
        }
        match serde_json::from_str(text).map_err(|e| bad(e.to_string()))? {
            Value::Object(m) => Self::from_json_map(m),
            other => Err(bad(format!("expected a JSON object, found {other}"))),
        }
    }

    /// As JSON text.
    pub fn to_json_text(&self) -> String {
        Value::Object(self.to_json_map()).to_string()
    }

    /// From an MCAP metadata record: string fields as they are, the others parsed as JSON; the record's
    /// own `format` and `version` are not provenance.
    pub fn from_metadata(md: &BTreeMap<String, String>) -> Result<Self> {
        let mut map = Map::new();
        for (k, v) in md {
            if RESERVED_KEYS.contains(&k.as_str()) {
                continue;
            }
            let value = if STRING_KEYS.contains(&k.as_str()) {
                Value::String(v.clone())
            } else {
                serde_json::from_str(v).unwrap_or_else(|_| Value::String(v.clone()))
            };
            map.insert(k.clone(), value);
        }
        Self::from_json_map(map).map_err(|e| bad(format!("metadata record: {e}")))
    }

    /// As an MCAP metadata record's entries.
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        self.to_json_map()
            .into_iter()
            .map(|(k, v)| match v {
                Value::String(s) => (k, s),
                v => (k, v.to_string()),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn simulated() -> Provenance {
        Provenance {
            world: Some("office".into()),
            place: Some("d".into()),
            case_index: Some(3),
            seed: Some(7),
            start_in_world: Some(Pose2::new(1.5, -2.0, 0.0)),
            config: Some(serde_json::json!({"error": 0.15})),
            ..Provenance::new()
        }
    }

    #[test]
    fn round_trips_through_metadata_json_and_text() {
        let p = simulated();
        assert_eq!(Provenance::from_metadata(&p.to_metadata()).ok(), Some(p.clone()));
        assert_eq!(Provenance::from_json_map(p.to_json_map()).ok(), Some(p.clone()));
        assert_eq!(Provenance::from_json_text(&p.to_json_text()).ok(), Some(p.clone()));
        // Strings stay plain in the metadata record, so that other tools read them as they are.
        assert_eq!(p.to_metadata().get("world").map(String::as_str), Some("office"));
        assert_eq!(p.to_metadata().get("case_index").map(String::as_str), Some("3"));
    }

    #[test]
    fn files_from_before_the_version_read_and_unknown_fields_stay() {
        let old: Map<String, Value> = serde_json::from_str(
            r#"{"world": "office", "place": "a", "start_in_world": {"x_m": 1.0, "y_m": 2.0, "heading_rad": 0.0}, "robot": "nomad"}"#,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let p = Provenance::from_json_map(old).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(p.provenance_version, 1);
        assert_eq!(p.start_in_world, Some(Pose2::new(1.0, 2.0, 0.0)));
        assert_eq!(p.other.get("robot"), Some(&Value::from("nomad")));
        assert_eq!(p.to_json_map().get("robot"), Some(&Value::from("nomad")));
        assert_eq!(Provenance::from_json_text("").ok(), Some(Provenance::new()));
    }

    #[test]
    fn a_wrong_type_or_a_newer_version_is_an_error() {
        let e = Provenance::from_json_text(r#"{"case_index": "three"}"#).err().map(|e| e.to_string());
        assert!(e.unwrap_or_default().contains("provenance"));
        let e = Provenance::from_json_text(r#"{"provenance_version": 9}"#).err().map(|e| e.to_string());
        assert!(e.unwrap_or_default().contains("newer"));
        // A world named like a number is still a string in a metadata record.
        let mut md = BTreeMap::new();
        md.insert("world".to_string(), "123".to_string());
        assert_eq!(Provenance::from_metadata(&md).ok().and_then(|p| p.world), Some("123".to_string()));
    }
}
