"""clamp_harness: In-process loop, ROS 2 launcher, bags, playback, tuning and the clamp CLI."""
