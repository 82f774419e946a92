"""Recording a trial: one Recorder (a TrialObserver) feeding a Rerun sink (trial.rrd) and an
MCAP sink (trial.mcap, foxglove.* schemas), and the reader that salvages a truncated MCAP."""

from flatten.record.config import RecordConfig
from flatten.record.events import Capture, Decision
from flatten.record.mcap_log import JsonDecoderFactory, LoggedMessage, McapLog, read_mcap
from flatten.record.recorder import Observers, Recorder, decode_jpeg, encode_jpeg

__all__ = ["Capture", "Decision", "JsonDecoderFactory", "LoggedMessage", "McapLog", "Observers", "RecordConfig", "Recorder",
           "decode_jpeg", "encode_jpeg", "read_mcap"]
