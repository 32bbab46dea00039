%YAML:1.0
---
image_width: 160
image_height: 120
M1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 162.0, 0.0, 86.10155525751125, 0.0, 162.0, 56.13378355474321, 0.0, 0.0, 1.0 ]
D1: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.0, 0.0, 0.0, 0.0, 0.0 ]
M2: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 162.0, 0.0, 86.10155525751125, 0.0, 162.0, 56.13378355474321, 0.0, 0.0, 1.0 ]
D2: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.0, 0.0, 0.0, 0.0, 0.0 ]
R: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0 ]
T: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ -0.12, -0.0, -0.0 ]
