# State of the art: actuation removed, the 8 actuated joints held at their initial pose (section 4.2).
name: locked
stiffness: 75.0
damping: 2.5
