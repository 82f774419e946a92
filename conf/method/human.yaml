# A person clicks the press point and the drag direction on a local web page; the run
# prints the page's URL (with its access token) when the trial begins.
name: human
params:
  host: 127.0.0.1       # anything but a loopback address also needs allow_remote: true
  port: 0               # 0: a free port
  allow_remote: false
  timeout_s: 300        # per step; then the trial ends with stop_reason timeout
