//! Motion control: a pure-pursuit path follower and a lidar safety filter.

pub mod follower;
pub mod safety;

pub use follower::{FollowerConfig, FollowerOutput, PathFollower};
pub use safety::{SafetyConfig, SafetyFilter};
pub mod cbf;
pub mod unstick;
