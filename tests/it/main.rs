//! The integration tests, in one test binary (one link instead of nine; run a part with
//! `cargo test --release --test it tune::`): end to end through the binary and the library, on
//! the shipped log, on logs recorded here, and on the real ROS 2 bags of `../shared/data`.

mod big_bag;
mod common;

mod adaptive;
mod architecture;
mod calibration;
mod csv_maneuvers;
mod evaluate;
mod fuzz;
mod identify;
mod large_bags;
mod laws;
mod linearised_laws;
mod mcap_robustness;
mod real_logs;
mod record;
mod recursive;
mod report;
mod report_overview;
mod ros1_bags;
mod ros2_bags;
mod safeguards;
mod scenario_sweep;
mod scenarios;
mod sqlite_bags;
mod stages;
mod survey;
mod tune;
mod ulog;
mod undeclared_limits;
