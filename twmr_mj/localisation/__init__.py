"""Localisation without a pose sensor (issue 16): the arena's map and ray caster
(:mod:`~twmr_mj.localisation.arena_map`), the encoder + gyro + lidar EKF
(:mod:`~twmr_mj.localisation.fused`) and the loop's onboard wiring of sensors and filter
(:mod:`~twmr_mj.localisation.onboard`)."""
