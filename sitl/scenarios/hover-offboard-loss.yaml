# Hover on a flight controller set up to land when the offboard computer goes silent:
# COM_OBL_RC_ACT 4 (Land) instead of PX4's default 0 (Position hold). Used with a link
# fault between the FCU and the companion computer: the FCU's own failsafe must take
# over, descend and disarm by itself.
version: 1
extends: hover
description: "Hover; the FCU lands on offboard loss (COM_OBL_RC_ACT = 4)"

fcu:
  COM_OBL_RC_ACT: 4
