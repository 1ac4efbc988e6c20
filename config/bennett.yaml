# The Bennett linkage: four revolute joints, opposite links equal (a = 1, alpha = 30 deg;
# b = sqrt(3), beta = 60 deg; a / sin(alpha) = b / sin(beta)). Overconstrained (5 cut equations, rank 2)
# and mobile (1 degree of freedom): drive R1 and the node solves R2 and R3.
name: bennett
ground: ground
bodies:
- ground
- l1
- l2
- l3
joints:
- name: R1
  type: revolute
  parent: ground
  child: l1
  q:
  - 0.6
- name: R2
  type: revolute
  parent: l1
  child: l2
  s_parent:
  - 1.0
  - 0.0
  - 0.0
  frame_parent:
  - 0.9659258262890683
  - 0.25881904510252074
  - 0.0
  - 0.0
  q:
  - 2.0
- name: R3
  type: revolute
  parent: l2
  child: l3
  s_parent:
  - 1.7320508075688774
  - 0.0
  - 0.0
  frame_parent:
  - 0.8660254037844386
  - 0.5
  - 0.0
  - 0.0
  q:
  - -0.5
- name: R4
  type: revolute
  parent: l3
  child: ground
  s_parent:
  - 1.0
  - 0.0
  - 0.0
  s_child:
  - -1.7320508075688774
  - 0.0
  - 0.0
  frame_parent:
  - 0.9659258262890683
  - 0.25881904510252074
  - 0.0
  - 0.0
  frame_child:
  - 0.8660254037844386
  - -0.5
  - 0.0
  - 0.0
  cut: true
