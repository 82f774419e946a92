# The calibration chessboard (flatten.calibration.Chessboard): print it at this size for
# the real cell; the simulators draw it. 8 x 5 inner corners of 25 mm squares.
inner_cols: 8
inner_rows: 5
square_m: 0.025
margin_m: 0.015
