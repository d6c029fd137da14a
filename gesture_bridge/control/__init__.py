"""Control: from gesture events to decoder commands, pure and clock-free: gesture control
(jogs, STOP, modes), point and go, task programs and the teleoperation maths."""
