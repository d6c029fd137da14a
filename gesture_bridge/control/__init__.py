"""Control: from gesture events to decoder commands, pure and clock-free: gesture control
(jogs, STOP, modes, arm), point and go, teaching task programs by gesture, the programs
themselves and the teleoperation maths."""
