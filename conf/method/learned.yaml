# A policy trained by python -m flatten.train (image only: any backend, the real cell too).
name: learned
params:
  checkpoint: ""        # required: the out= directory of python -m flatten.train
  threads: 1            # PyTorch's CPU threads
  max_angle_deg: 90     # drags within this of straight out from the cloth's centre of mass (the paper's
                        # rule: away from it); 180: every direction, which the value policies take along
                        # the edge or inward, where their data hardly go (experiments/learning/README.md)
