(sample)
(post: grblHAL grblhal)
(machine: 3018 desktop router Grbl 1.1)
(date: 2026-01-01)
(tools: T1 6 mm flat end mill, T2 3 mm ball fine)
(bounds mm: X-10:45 Y-10:20 Z-6:10)
(estimated time: 0:01:28)
(rewrites by this post grblhal:)
(2 x a 2 s dwell after each spindle start)
(1 x arcs of more than 360 degrees split into pieces)
G21 G90 G94 G17 G54
(pocket pocket, T1 6 mm flat end mill)
G53 G0 Z0
T1 M6
S12000 M3
G4 P2
M8
X0 Y0 Z10
X10 Z2
G1 Z-1 F300
G17 G3 X0 Y10 I-10 J0 F800
G2 X0 Y10 I0 J-10
X0 Y10 Z-2 I0 J-10
X0 Y10 Z-3 I0 J-10
G1 X20
G18 G3 X30 Z7 I10 K0 F500
G0 Z10
M9
M7
G17 G98 G81 X5 Y20 Z-6 R2 F120
X15 Z-6 R2
G99 G83 X25 Z-6 R2 Q2.5
G80
G0 Z10
G98 G82 X35 Z-6 R2 P0.5
G73 X45 Z-6 R2 Q1.5
G80
G0 X45
M5
M9
G53 G0 Z0
T2 M6
S8000 M4
G4 P2
X0 Y0 Z10
G1 X0.123 Y-5.432 Z-0.5 F150
G2 X10.123 Y-5.432 I5 J0
G4 P1.25
M1
G0 Z10
M5
M9
G53 G0 Z0
M5
M9
M30
