"""The simulated robot agent: kinematics, plan following, conflict prediction, Zenoh wiring."""
