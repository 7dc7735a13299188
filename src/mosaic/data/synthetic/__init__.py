"""A synthetic CY101: frames, audio and joint torques whose signals follow the objects' catalog
properties."""

#: the demo's behaviors (a camera-only one and two interactive ones)
DEMO_BEHAVIORS = "look,lift_slow,shake"
#: heavy full metal cans, light soft foam noodles, light empty metal tins: weight, hardness,
#: material, fullness and colour all differ, and 12 of the 14 fetch levels can be formed from their
#: 15 objects.
DEMO_CATEGORIES = "cannedfood,noodle,tin"
