# The spatial four-bar of "A Variational Approach for the Design of the Spatial Four-Bar
# Mechanism" (Table 1, Eqs. 52-56). Lengths in the paper's unit; q_deg are the initial estimates
# of Table 2, column 2. C12 is printed to four digits in the paper and is projected to the nearest
# rotation on loading.
name: spatial_fourbar
ground: ground
bodies: [ground, crank, coupler, rocker]
joints:
  - name: R41
    type: revolute
    parent: ground
    child: crank
    s_parent: [0, 0, 0]
    s_child: [0, 0, 0]
    frame_parent: [[0, 0, 1], [0, -1, 0], [1, 0, 0]]
    frame_child: [1, 0, 0, 0]
    q_deg: [0]
  - {name: U12, type: universal, parent: crank, child: coupler, s_parent: [2, 0, 0],
     frame_parent: [[0.9293, 0.3693, 0], [-0.2768, 0.6967, 0.6618], [0.2444, -0.6150, 0.7497]],
     q_deg: [180, 227.6]}
  - {name: R43, type: revolute, parent: ground, child: rocker, s_parent: [-4, -8.5, 0],
     frame_parent: [[1, 0, 0], [0, 0, -1], [0, 1, 0]], q_deg: [208.3]}
  - {name: S23, type: spherical, parent: coupler, child: rocker,
     s_parent: [0, -12.2, 0], s_child: [0, -7.4, 0], cut: true}
