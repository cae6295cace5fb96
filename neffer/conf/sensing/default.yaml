# The sensing block (neffer.sensing): sensor-like inputs for the perception demo, drawn like
# what the robot's sensors read (neffer.sensing.sensor_like) and scaled by eq. (1) with the
# world's gammas. The afferent map onto the CNN is fixed (Fig. 2b, neffer.sensing.AFFERENT_CELLS).
p_none: 0.5                             # chance that a sensor sees nothing
obstacle_range: ${world.obstacle_range} # px
target_range: ${world.target_range}     # px
