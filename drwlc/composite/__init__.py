"""The augmentation Checking's composites and the crop pose model's crops share: background photos
loaded and cropped, procedural textures, cut-outs pasted, occluders, light and shadows, camera
noise. Plain numbers in: no function here reads a stage's config."""
