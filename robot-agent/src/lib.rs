//! One robot's brain (DESIGN §1, §6).

pub mod brain;
pub mod control;
pub mod exploration;
pub mod mapping;
pub mod planning;
