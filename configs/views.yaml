# Named views for a manifest entry's `view` key (physcomp.metrics.view.View; docs/evaluate.md):
# azimuth and elevation in degrees (azimuth 0 looks along +y, 90 from +x towards -x; elevation
# raises the camera), distance of a perspective camera from the shape's bounding-box centre in
# longest sides of the box (omitted: orthographic).
default:
  # The default camera of SPEC section 4: orthographic, looking along +y.
  azimuth_deg: 0.0
  elevation_deg: 0.0
triposr:
  # TripoSR's input view: its outputs are in the frame of the input camera, which sits on +x
  # (azimuth 0 of TripoSR's tsr/utils.get_spherical_cameras: "x back, y right, z up"), at
  # elevation 0 and distance 1.9 in TripoSR's units (TSR.render), where an output's longest side
  # is about 1 (triposr_chair_mesh.obj: 1.02).
  azimuth_deg: 90.0
  elevation_deg: 0.0
  distance: 1.9
