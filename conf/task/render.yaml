# MP4 and filmstrip of one test case (render.case), controller beside the baseline.
name: render
control_hz: 1000.0
substeps: 1
