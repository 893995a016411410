//! 3-D scene entities (`foxglove.SceneUpdate`): true bodies and estimate ghosts, each
//! agent's goal, path, frontier clusters, predicted hull and believed neighbours (all in
//! its `odom` frame, as the agent sent them), and the radio links between true positions.
//!
//! Each topic replaces its entities by id; something that disappeared (no goal any more,
//! no hull) is deleted by id, so a viewer never shows a stale goal.

use foxglove::messages::{
    line_primitive, scene_entity_deletion, ArrowPrimitive, Color, CylinderPrimitive, LinePrimitive,
    Point3, SceneEntity, SceneEntityDeletion, SceneUpdate, SpherePrimitive, TextPrimitive,
};
use ipc_types::viz::VizFrame;
use ipc_types::Pose2;

use super::{at, colour, pose3, stamp, vec3};
use crate::recording::topics;

/// Entity ids the replay reads back from `/robot_i/plan`.
pub const GOAL_ID: &str = "goal";
pub const PATH_ID: &str = "path";

/// Height at which flat overlays are drawn above the maps.
const Z_OVERLAY_M: f64 = 0.05;

fn entity(id: &str, frame: &str, sim_time_s: f64, frame_locked: bool) -> SceneEntity {
    SceneEntity {
        timestamp: Some(stamp(sim_time_s)),
        frame_id: frame.to_string(),
        id: id.to_string(),
        lifetime: None,
        frame_locked,
        ..SceneEntity::default()
    }
}

fn delete(id: &str, sim_time_s: f64) -> SceneEntityDeletion {
    SceneEntityDeletion {
        timestamp: Some(stamp(sim_time_s)),
        r#type: scene_entity_deletion::Type::MatchingId as i32,
        id: id.to_string(),
    }
}

fn text(x_m: f64, y_m: f64, z_m: f64, s: String, c: Color) -> TextPrimitive {
    TextPrimitive {
        pose: Some(at(x_m, y_m, z_m)),
        billboard: true,
        font_size: 13.0,
        scale_invariant: true,
        color: Some(c),
        text: s,
    }
}

fn point(x: f64, y: f64) -> Point3 {
    Point3 {
        x,
        y,
        z: Z_OVERLAY_M,
    }
}

fn line(
    kind: line_primitive::Type,
    pts: Vec<Point3>,
    c: Color,
    thickness_px: f64,
) -> LinePrimitive {
    LinePrimitive {
        r#type: kind as i32,
        pose: Some(pose3(Pose2::IDENTITY, 0.0)),
        thickness: thickness_px,
        scale_invariant: true,
        points: pts,
        color: Some(c),
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

fn body(radius_m: f64, c: Color, z_m: f64) -> (CylinderPrimitive, ArrowPrimitive) {
    (
        CylinderPrimitive {
            pose: Some(at(0.0, 0.0, z_m)),
            size: Some(vec3(2.0 * radius_m, 2.0 * radius_m, 0.15)),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: Some(c),
        },
        ArrowPrimitive {
            pose: Some(at(0.0, 0.0, z_m + 0.1)),
            shaft_length: 1.5 * radius_m,
            shaft_diameter: 0.03,
            head_length: 0.08,
            head_diameter: 0.08,
            color: Some(c),
        },
    )
}

/// One robot for [`robots_scene`].
pub struct RobotMark<'a> {
    pub id: usize,
    pub state: &'a str,
    pub rgb: [u8; 3],
    /// Whether the agent has reported an estimate yet (no ghost before).
    pub has_estimate: bool,
}

/// True bodies (locked to `base_i`, labelled with id and state) and translucent ghosts of
/// the estimates (locked to `base_est_i`): they follow `/tf`, so this is sent once a second.
pub fn robots_scene(robots: &[RobotMark<'_>], radius_m: f64, sim_time_s: f64) -> SceneUpdate {
    let mut entities = Vec::new();
    for r in robots {
        let mut e = entity(
            &format!("robot_{}", r.id),
            &topics::base(r.id),
            sim_time_s,
            true,
        );
        let (cyl, arrow) = body(radius_m, colour(r.rgb, 1.0), 0.075);
        e.cylinders.push(cyl);
        e.arrows.push(arrow);
        e.texts.push(text(
            0.0,
            0.0,
            0.45,
            format!("{} {}", r.id, r.state),
            colour([20, 20, 20], 1.0),
        ));
        entities.push(e);
        if r.has_estimate {
            let mut g = entity(
                &format!("estimate_{}", r.id),
                &topics::base_est(r.id),
                sim_time_s,
                true,
            );
            let (cyl, arrow) = body(radius_m, colour(r.rgb, 0.35), 0.08);
            g.cylinders.push(cyl);
            g.arrows.push(arrow);
            entities.push(g);
        }
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// The goal (a sphere labelled with its source) and the planned path.
pub fn plan_scene(f: &VizFrame, frame: &str, rgb: [u8; 3], sim_time_s: f64) -> SceneUpdate {
    let mut u = SceneUpdate::default();
    match f.goal {
        Some((gx, gy)) if gx.is_finite() && gy.is_finite() => {
            let mut e = entity(GOAL_ID, frame, sim_time_s, false);
            e.spheres.push(SpherePrimitive {
                pose: Some(at(gx as f64, gy as f64, Z_OVERLAY_M + 0.1)),
                size: Some(vec3(0.25, 0.25, 0.25)),
                color: Some(colour(rgb, 0.9)),
            });
            let label = if f.goal_source.is_empty() {
                format!("goal {}", f.robot)
            } else {
                format!("goal {} ({})", f.robot, f.goal_source)
            };
            e.texts
                .push(text(gx as f64, gy as f64, 0.45, label, colour(rgb, 1.0)));
            u.entities.push(e);
        }
        _ => u.deletions.push(delete(GOAL_ID, sim_time_s)),
    }
    let pts: Vec<Point3> = f
        .path
        .iter()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|&(x, y)| point(x as f64, y as f64))
        .collect();
    if pts.len() >= 2 {
        let mut e = entity(PATH_ID, frame, sim_time_s, false);
        e.lines.push(line(
            line_primitive::Type::LineStrip,
            pts,
            colour(rgb, 0.9),
            3.0,
        ));
        u.entities.push(e);
    } else {
        u.deletions.push(delete(PATH_ID, sim_time_s));
    }
    u
}

/// Frontier clusters as spheres whose diameter grows with the cluster's size.
pub fn frontiers_scene(f: &VizFrame, frame: &str, rgb: [u8; 3], sim_time_s: f64) -> SceneUpdate {
    let mut e = entity("frontiers", frame, sim_time_s, false);
    for &(x, y, cells) in &f.frontiers {
        if !(x.is_finite() && y.is_finite()) {
            continue;
        }
        let d = (0.08 + 0.02 * (cells as f64).sqrt()).min(0.6);
        e.spheres.push(SpherePrimitive {
            pose: Some(at(x as f64, y as f64, Z_OVERLAY_M)),
            size: Some(vec3(d, d, d)),
            color: Some(colour(rgb, 0.55)),
        });
    }
    SceneUpdate {
        deletions: vec![delete("frontiers", sim_time_s)],
        entities: vec![e],
    }
}

/// Algorithm 2's linearized predicted hull as a closed line (`seal`; deleted otherwise).
pub fn hull_scene(f: &VizFrame, frame: &str, rgb: [u8; 3], sim_time_s: f64) -> SceneUpdate {
    let pts: Vec<Point3> = f
        .hull
        .iter()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|&(x, y)| point(x as f64, y as f64))
        .collect();
    if pts.len() < 3 {
        return SceneUpdate {
            deletions: vec![delete("hull", sim_time_s)],
            entities: Vec::new(),
        };
    }
    let mut e = entity("hull", frame, sim_time_s, false);
    e.lines.push(line(
        line_primitive::Type::LineLoop,
        pts,
        colour(rgb, 0.8),
        2.0,
    ));
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![e],
    }
}

/// Where the agent believes each neighbour is (small labelled discs in its `odom`).
pub fn neighbours_scene(
    f: &VizFrame,
    frame: &str,
    colour_of: impl Fn(usize) -> [u8; 3],
    sim_time_s: f64,
) -> SceneUpdate {
    let mut e = entity("neighbours", frame, sim_time_s, false);
    for &(j, x, y) in &f.neighbours {
        if !(x.is_finite() && y.is_finite()) {
            continue;
        }
        let c = colour(colour_of(j as usize), 0.7);
        e.cylinders.push(CylinderPrimitive {
            pose: Some(at(x as f64, y as f64, Z_OVERLAY_M)),
            size: Some(vec3(0.15, 0.15, 0.04)),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: Some(c),
        });
        e.texts.push(text(
            x as f64,
            y as f64,
            0.3,
            format!("{}→{}?", f.robot, j),
            c,
        ));
    }
    SceneUpdate {
        deletions: vec![delete("neighbours", sim_time_s)],
        entities: vec![e],
    }
}

/// A radio link between two robots' true positions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    pub a: usize,
    pub b: usize,
    pub a_xy: (f64, f64),
    pub b_xy: (f64, f64),
    /// Mean RSSI of the directions in range.
    pub rssi_dbm: f64,
    /// Whether an envelope got through (either direction) this tick.
    pub delivered: bool,
}

/// Colour of an RSSI: green at −40 dBm and above, red at −90 dBm and below.
pub fn rssi_rgb(rssi_dbm: f64) -> [u8; 3] {
    let t = ((rssi_dbm + 90.0) / 50.0).clamp(0.0, 1.0);
    [
        (220.0 * (1.0 - t) + 30.0 * t) as u8,
        (40.0 * (1.0 - t) + 170.0 * t) as u8,
        40,
    ]
}

/// The links of a tick, one line each (labelled with the RSSI); the previous ones are
/// replaced whole.
pub fn links_scene(links: &[Link], sim_time_s: f64) -> SceneUpdate {
    let mut e = entity("links", topics::WORLD, sim_time_s, false);
    for l in links {
        let c = colour(rssi_rgb(l.rssi_dbm), if l.delivered { 0.95 } else { 0.45 });
        e.lines.push(line(
            line_primitive::Type::LineStrip,
            vec![point(l.a_xy.0, l.a_xy.1), point(l.b_xy.0, l.b_xy.1)],
            c,
            if l.delivered { 3.0 } else { 1.5 },
        ));
        e.texts.push(text(
            (l.a_xy.0 + l.b_xy.0) / 2.0,
            (l.a_xy.1 + l.b_xy.1) / 2.0,
            0.2,
            format!("{:.0} dBm", l.rssi_dbm),
            c,
        ));
    }
    SceneUpdate {
        deletions: vec![delete("links", sim_time_s)],
        entities: vec![e],
    }
}

/// The goal and path of a `/robot_i/plan` update (`None` / empty where it deleted them;
/// `(None, None)` entries mean "unchanged").
pub struct PlanUpdate {
    pub goal: Option<Option<(f64, f64)>>,
    pub path: Option<Vec<(f64, f64)>>,
}

/// Reads a [`plan_scene`] back (the replay).
pub fn read_plan(u: &SceneUpdate) -> PlanUpdate {
    let mut out = PlanUpdate {
        goal: None,
        path: None,
    };
    for d in &u.deletions {
        match d.id.as_str() {
            GOAL_ID => out.goal = Some(None),
            PATH_ID => out.path = Some(Vec::new()),
            _ => {}
        }
    }
    for e in &u.entities {
        match e.id.as_str() {
            GOAL_ID => {
                let p = e
                    .spheres
                    .first()
                    .and_then(|s| s.pose.as_ref())
                    .and_then(|p| p.position.as_ref())
                    .map(|v| (v.x, v.y));
                out.goal = Some(p);
            }
            PATH_ID => {
                out.path = Some(
                    e.lines
                        .first()
                        .map(|l| l.points.iter().map(|p| (p.x, p.y)).collect())
                        .unwrap_or_default(),
                );
            }
            _ => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_round_trips_and_deletes() {
        let f = VizFrame {
            robot: 1,
            goal: Some((2.0, 3.0)),
            goal_source: "region".into(),
            path: vec![(0.0, 0.0), (1.0, 1.5), (2.0, 3.0)],
            ..VizFrame::default()
        };
        let u = plan_scene(&f, "odom_1", [1, 2, 3], 4.0);
        let p = read_plan(&u);
        assert_eq!(p.goal, Some(Some((2.0, 3.0))));
        assert_eq!(p.path.map(|v| v.len()), Some(3));
        let empty = plan_scene(&VizFrame::default(), "odom_1", [1, 2, 3], 5.0);
        assert!(empty.entities.is_empty());
        let p = read_plan(&empty);
        assert_eq!(p.goal, Some(None));
        assert_eq!(p.path, Some(Vec::new()));
    }

    #[test]
    fn scenes_skip_non_finite_points() {
        let f = VizFrame {
            frontiers: vec![(f32::NAN, 0.0, 4), (1.0, 1.0, 9)],
            hull: vec![(0.0, 0.0), (1.0, 0.0)],
            neighbours: vec![(2, f32::INFINITY, 0.0)],
            ..VizFrame::default()
        };
        assert_eq!(
            frontiers_scene(&f, "odom_0", [0; 3], 1.0).entities[0]
                .spheres
                .len(),
            1
        );
        assert!(hull_scene(&f, "odom_0", [0; 3], 1.0).entities.is_empty());
        assert!(neighbours_scene(&f, "odom_0", |_| [0; 3], 1.0).entities[0]
            .cylinders
            .is_empty());
        assert_eq!(rssi_rgb(-100.0), rssi_rgb(-90.0));
    }
}
