//! Maneuver annotations: a column whose cells name the maneuver a row belongs to (`kind` or
//! `kind: name`, or a name whose kind the map's `[maneuvers] kinds` gives; empty between
//! maneuvers). A run of equal cells is one maneuver, written as a
//! start and an end message on the maneuver topic, as `record` writes them.

use crate::base::ManeuverKind;
use crate::log::cdr::CdrWriter;
use crate::log::lolo::topics;
use crate::log::LogError;

use super::rows::Cell;
use super::summary::ImportSummary;
use super::writer::{header, Out};

/// The maneuver kinds an annotation cell may name (as `record` writes them).
const KINDS: [ManeuverKind; 5] = [
    ManeuverKind::Hold,
    ManeuverKind::Speed,
    ManeuverKind::Pitch,
    ManeuverKind::Yaw,
    ManeuverKind::Differential,
];

/// What an annotation cell names.
#[derive(Debug, Clone, PartialEq)]
struct Annotation {
    kind: ManeuverKind,
    /// Empty when the cell gives only the kind.
    name: String,
}

/// An annotation cell: `kind` or `kind: name`, or a name whose kind the map gives (by the name
/// or its beginning, `kinds` longest first); empty between maneuvers.
fn parse_annotation(
    cell: &str,
    kinds: &[(String, ManeuverKind)],
) -> Result<Option<Annotation>, String> {
    let cell = cell.trim();
    if cell.is_empty() || cell == "-" || cell.eq_ignore_ascii_case("none") {
        return Ok(None);
    }
    let (kind, name) = match cell.split_once(':') {
        Some((k, n)) => (k.trim(), n.trim()),
        None => (cell, ""),
    };
    let kind = kind.to_ascii_lowercase();
    if let Some(kind) = KINDS.into_iter().find(|k| k.as_str() == kind) {
        return Ok(Some(Annotation {
            kind,
            name: name.to_string(),
        }));
    }
    let lower = cell.to_lowercase();
    if let Some((_, kind)) = kinds
        .iter()
        .find(|(prefix, _)| lower.starts_with(prefix.as_str()))
    {
        return Ok(Some(Annotation {
            kind: *kind,
            name: cell.to_string(),
        }));
    }
    let names: Vec<&str> = KINDS.iter().map(ManeuverKind::as_str).collect();
    Err(format!(
        "`{cell}`: neither a kind ({}) nor a name the map gives a kind (a cell is `kind`, \
         `kind: name`, or a name with its kind in [maneuvers] kinds, e.g. kinds = {{ zigzag = \"yaw\" }})",
        names.join(", ")
    ))
}

/// An open annotated maneuver.
struct Open {
    kind: ManeuverKind,
    name: String,
    index: u32,
    /// The cell that opened it: the maneuver lasts while the cells are the same.
    cell: String,
}

/// A `lolo_id_msgs/msg/Maneuver` message: `event` 0 starts the maneuver, 1 ends it.
fn maneuver_msg(t_ns: u64, event: u8, m: &Open, detail: &str) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, t_ns, "");
    w.u8(event);
    w.string(m.kind.as_str());
    w.u32(m.index);
    w.string(&m.name);
    w.string("{}");
    w.string(detail);
    w.into_bytes()
}

/// The annotation column as the rows go by: the maneuver open, the index the next one gets,
/// and the map's kinds of maneuver names.
#[derive(Default)]
pub(super) struct Annotations {
    open: Option<Open>,
    next_index: u32,
    kinds: Vec<(String, ManeuverKind)>,
}

impl Annotations {
    /// No maneuver open yet; the names' kinds from the map's `[maneuvers]`.
    pub(super) fn new(m: Option<&super::map::ManeuverColumn>) -> Annotations {
        Annotations {
            kinds: m.map(|m| m.kinds_by_prefix()).unwrap_or_default(),
            ..Annotations::default()
        }
    }

    /// The annotation cell of the row on `line`, at `t_ns`: a cell unlike the one before ends
    /// the open maneuver and starts the one it names, if it names one.
    pub(super) fn row(
        &mut self,
        cell: Cell,
        line: u64,
        t_ns: u64,
        o: &mut Out,
        sum: &mut ImportSummary,
    ) -> Result<(), LogError> {
        let parsed = match cell {
            Cell::Empty => Ok(None),
            Cell::Text(s) => parse_annotation(s, &self.kinds),
            Cell::NotUtf8 => Err("not UTF-8".to_string()),
        };
        let now = match parsed {
            Ok(a) => a,
            Err(why) => {
                sum.bad_annotations.add(|| format!("line {line}: {why}"));
                // An unreadable cell neither starts nor ends a maneuver.
                return Ok(());
            }
        };
        let text = match cell {
            Cell::Text(s) => s,
            Cell::Empty | Cell::NotUtf8 => "",
        };
        let same = match (&self.open, &now) {
            (Some(a), Some(_)) => a.cell == text,
            (None, None) => true,
            _ => false,
        };
        if same {
            return Ok(());
        }
        if let Some(a) = self.open.take() {
            o.put(topics::MANEUVER, t_ns, &maneuver_msg(t_ns, 1, &a, ""))?;
        }
        if let Some(now) = now {
            self.start(now, text, line, t_ns, o)?;
            sum.maneuvers += 1;
        }
        Ok(())
    }

    /// Opens the maneuver a cell names (an unnamed one is called after its kind and index).
    fn start(
        &mut self,
        now: Annotation,
        text: &str,
        line: u64,
        t_ns: u64,
        o: &mut Out,
    ) -> Result<(), LogError> {
        let index = self.next_index;
        self.next_index += 1;
        let name = if now.name.is_empty() {
            format!("{} {index}", now.kind.as_str())
        } else {
            now.name
        };
        let a = Open {
            kind: now.kind,
            name,
            index,
            cell: text.to_string(),
        };
        o.put(
            topics::MANEUVER,
            t_ns,
            &maneuver_msg(t_ns, 0, &a, &format!("from the CSV, line {line}")),
        )?;
        self.open = Some(a);
        Ok(())
    }

    /// Ends a maneuver still open at the last row, at `last_ns`.
    pub(super) fn finish(mut self, last_ns: Option<u64>, o: &mut Out) -> Result<(), LogError> {
        if let (Some(a), Some(t)) = (self.open.take(), last_ns) {
            o.put(
                topics::MANEUVER,
                t,
                &maneuver_msg(t, 1, &a, "the CSV ends inside the maneuver"),
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_name_takes_the_kind_of_the_longest_matching_beginning_the_map_gives() {
        let m = super::super::map::ManeuverColumn {
            column: "m".into(),
            kinds: [
                ("zigzag".to_string(), ManeuverKind::Yaw),
                ("Step".to_string(), ManeuverKind::Speed),
                ("step_fin".to_string(), ManeuverKind::Pitch),
            ]
            .into(),
        };
        let kinds = m.kinds_by_prefix();
        let parse = |c: &str| parse_annotation(c, &kinds).map(|a| a.map(|a| (a.kind, a.name)));
        use ManeuverKind::*;
        assert_eq!(
            parse("zigzag 20/20"),
            Ok(Some((Yaw, "zigzag 20/20".into())))
        );
        assert_eq!(parse("STEP 1"), Ok(Some((Speed, "STEP 1".into()))));
        assert_eq!(parse("step_fin_5"), Ok(Some((Pitch, "step_fin_5".into()))));
        // A kind's own name still comes first, and an empty cell is no maneuver.
        assert_eq!(parse("yaw: turn"), Ok(Some((Yaw, "turn".into()))));
        assert_eq!(parse(" "), Ok(None));
        let err = parse("circle").unwrap_err();
        assert!(err.contains("[maneuvers] kinds"), "{err}");
    }
}
