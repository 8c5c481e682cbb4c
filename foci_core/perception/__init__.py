"""What several plugins share of perception: point-cloud utilities (`pointcloud`), clouds in an
object's own frame (`canonical`), object tracks along a demo through its grasps (`tracking`),
and obstacles read off the camera's scene cloud (`obstacles`)."""
