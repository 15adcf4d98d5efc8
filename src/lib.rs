//! lolo-id: offline system identification and auto-tuning of the motion control of the
//! AUV Maribot LoLo, from ROS 2 MCAP logs.
//!
//! The modules follow the pipeline (log → dataset → segments → models → gains → report):
//! [`vehicle`] and [`sim`] are the truth simulator and its maneuver plans, [`control`] the
//! controllers the vehicle runs, [`log`] the MCAP / CDR / ros2msg layer.

pub mod control;
pub mod log;
pub mod sim;
pub mod vehicle;
