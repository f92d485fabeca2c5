"""The capture: the simulated rig around the demo object, a user's folder imported into its layout, or
photos alone made into one (structure from motion, orientation, masks from the geometry)."""
