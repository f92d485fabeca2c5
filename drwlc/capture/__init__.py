"""The capture: the simulated rig around the demo object, or a user's folder imported into its layout."""
