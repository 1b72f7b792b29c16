# State of the art: actuation removed, the 8 actuated joints held at their initial pose (section 4.2)
# by controller.stiffness / controller.damping, whose defaults are safefall.simulation.model.HOLD_STIFFNESS /
# HOLD_DAMPING (75 Nm/rad, 2.5 Nms/rad); override them here or on the command line.
name: locked
