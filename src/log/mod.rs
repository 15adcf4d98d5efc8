//! MCAP in and out, the CDR codec and the ros2msg schemas.
