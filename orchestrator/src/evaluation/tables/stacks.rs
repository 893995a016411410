//! What a table column is: one (strategy, localization, mapping) stack, never a pool of
//! runs that only share a strategy (issue 12, item 6.3), and the protocols that give each
//! bench method its stack.

use std::fmt;
use std::str::FromStr;

use ipc_types::config::{Localization, Mapping, Strategy};
use serde::{Deserialize, Serialize};

/// The three modes of a run: what a table cell is keyed by.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Stack {
    pub strategy: String,
    pub localization: String,
    pub mapping: String,
}

impl Stack {
    pub fn new(strategy: &str, localization: &str, mapping: &str) -> Stack {
        Stack {
            strategy: strategy.to_string(),
            localization: localization.to_string(),
            mapping: mapping.to_string(),
        }
    }

    /// The stack a report.json says its run used; `None` without `run.strategy`. Reports
    /// from before `run.mapping` existed are read as `gp` (the only map then).
    pub fn of_report(report: &serde_json::Value) -> Option<Stack> {
        let run = &report["run"];
        Some(Stack::new(
            run["strategy"].as_str()?,
            run["localization"].as_str().unwrap_or("seal"),
            run["mapping"].as_str().unwrap_or("gp"),
        ))
    }

    /// Whether this build can run the stack (all three names parse).
    pub fn implemented(&self) -> bool {
        self.strategy.parse::<Strategy>().is_ok()
            && self.localization.parse::<Localization>().is_ok()
            && self.mapping.parse::<Mapping>().is_ok()
    }

    /// A file-name-safe key, `strategy_localization_mapping`.
    pub fn slug(&self) -> String {
        format!("{}_{}_{}", self.strategy, self.localization, self.mapping)
    }
}

/// `strategy / localization / mapping`, e.g. `seal / seal / gp`.
impl fmt::Display for Stack {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} / {} / {}",
            self.strategy, self.localization, self.mapping
        )
    }
}

/// Which stack each bench method runs with (`--protocol`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Protocol {
    /// Every method with the same `--localization` and `--mapping` (default `seal` and
    /// `gp`): the strategies compared on equal footing.
    #[default]
    SameStack,
    /// Each method with the stack the paper compared it with (Table I): SEAL = seal /
    /// seal / gp, SLAM+RRT = rrt / slam-known-start / log-odds, DRL = voronoi (stand-in) /
    /// slam-known-start / log-odds; methods the paper did not run get the baselines' stack.
    Paper,
}

impl Protocol {
    pub fn as_str(self) -> &'static str {
        match self {
            Protocol::SameStack => "same-stack",
            Protocol::Paper => "paper",
        }
    }
}

impl FromStr for Protocol {
    type Err = String;
    fn from_str(s: &str) -> Result<Protocol, String> {
        match s {
            "same-stack" => Ok(Protocol::SameStack),
            "paper" => Ok(Protocol::Paper),
            other => Err(format!(
                "unknown protocol {other:?}; use same-stack or paper"
            )),
        }
    }
}

impl fmt::Display for Protocol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The bench's default methods (strategies).
pub const DEFAULT_METHODS: &[&str] = &[
    "seal",
    "nearest-frontier",
    "voronoi",
    "rrt",
    "mmpf",
    "utility",
];
/// The methods of the paper's Table I, the default of `--protocol paper`.
pub const PAPER_METHODS: &[&str] = &["seal", "rrt", "voronoi"];
/// The stack the paper ran its baselines with: SLAM from known start poses, an occupancy
/// grid, no RSSI.
pub const PAPER_BASELINE_LOCALIZATION: &str = "slam-known-start";
pub const PAPER_BASELINE_MAPPING: &str = "log-odds";
/// Footnote of the Voronoi stand-in column.
pub const DRL_FOOTNOTE: &str = "Voronoi partition (frontiers of the robot's own Voronoi cell, \
     after Hu et al.) stands in for the paper's DRL method, whose learned controller is not \
     reproduced.";

/// One column of the bench tables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Column {
    pub stack: Stack,
    /// The paper's name of the method (`--protocol paper`), e.g. `SLAM+RRT`.
    pub paper_name: Option<String>,
    /// Printed under the tables that show this column.
    pub footnote: Option<String>,
}

impl Column {
    pub fn of_stack(stack: Stack) -> Column {
        Column {
            stack,
            paper_name: None,
            footnote: None,
        }
    }

    /// The heading: the stack, after the paper's name when there is one
    /// (`SLAM+RRT (rrt / slam-known-start / log-odds)`).
    pub fn label(&self) -> String {
        match &self.paper_name {
            Some(n) => format!("{n} ({})", self.stack),
            None => self.stack.to_string(),
        }
    }
}

/// The columns of a bench: each method with its stack under `protocol`. `localization`
/// and `mapping` apply to `same-stack` only (`None`: seal and gp); with `paper` giving
/// either is an error, as the protocol fixes them.
pub fn columns(
    protocol: Protocol,
    methods: &[String],
    localization: Option<&str>,
    mapping: Option<&str>,
) -> Result<Vec<Column>, String> {
    let mut out: Vec<Column> = Vec::new();
    for m in methods {
        let col = match protocol {
            Protocol::SameStack => {
                let loc = localization.unwrap_or("seal");
                let map = mapping.unwrap_or("gp");
                loc.parse::<Localization>()
                    .map_err(|e| format!("--localization: {e}"))?;
                map.parse::<Mapping>()
                    .map_err(|e| format!("--mapping: {e}"))?;
                Column::of_stack(Stack::new(m, loc, map))
            }
            Protocol::Paper => {
                if localization.is_some() || mapping.is_some() {
                    return Err("--protocol paper fixes each method's localization and \
                                mapping; leave out --localization and --mapping"
                        .into());
                }
                paper_column(m)
            }
        };
        if !out.iter().any(|c| c.stack == col.stack) {
            out.push(col);
        }
    }
    Ok(out)
}

/// A method's column under `--protocol paper`.
fn paper_column(method: &str) -> Column {
    let baseline = |name: Option<&str>, footnote: Option<&str>| Column {
        stack: Stack::new(method, PAPER_BASELINE_LOCALIZATION, PAPER_BASELINE_MAPPING),
        paper_name: name.map(str::to_string),
        footnote: footnote.map(str::to_string),
    };
    match method {
        "seal" => Column {
            stack: Stack::new("seal", "seal", "gp"),
            paper_name: Some("SEAL".into()),
            footnote: None,
        },
        "rrt" => baseline(Some("SLAM+RRT"), None),
        "voronoi" => baseline(
            Some("DRL† (stand-in: Voronoi partition)"),
            Some(DRL_FOOTNOTE),
        ),
        _ => baseline(None, None),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn same_stack_gives_every_method_the_same_modes() {
        let c = columns(Protocol::SameStack, &names(DEFAULT_METHODS), None, None).unwrap();
        assert_eq!(c.len(), 6);
        assert!(c
            .iter()
            .all(|c| c.stack.localization == "seal" && c.stack.mapping == "gp"));
        assert_eq!(c[0].label(), "seal / seal / gp");
        assert!(c.iter().all(|c| c.stack.implemented()));
        let e = columns(Protocol::SameStack, &names(&["rrt"]), Some("gps"), None).unwrap_err();
        assert!(e.contains("gps"), "{e}");
    }

    #[test]
    fn paper_protocol_uses_the_papers_stacks_and_names() {
        let c = columns(Protocol::Paper, &names(PAPER_METHODS), None, None).unwrap();
        assert_eq!(c[0].label(), "SEAL (seal / seal / gp)");
        assert_eq!(c[1].label(), "SLAM+RRT (rrt / slam-known-start / log-odds)");
        assert!(c[2].label().contains("Voronoi") && c[2].footnote.is_some());
        assert_eq!(
            c[2].stack,
            Stack::new("voronoi", "slam-known-start", "log-odds")
        );
        assert!(c.iter().all(|c| c.stack.implemented()));
        assert!(columns(Protocol::Paper, &names(&["seal"]), Some("seal"), None).is_err());
        assert_eq!("paper".parse::<Protocol>().unwrap(), Protocol::Paper);
        assert!("both".parse::<Protocol>().is_err());
    }
}
