# @package _global_
# Protocol 3 (SPEC / paper Sec. V): 512 fixed conditions at 3.84 mm; residual x3 seeds vs nominal.
# The paper evaluates this in simulation with the training settings (60 Hz control); pass
# env.control_hz=20 to evaluate at the hardware rate instead. The paper's numbers:
# conf/protocol/paper/deployment_matched.yaml.
#   python -m bookrl.protocol +protocol=deployment_matched protocol.residual=[r0.pt,r1.pt,r2.pt]
protocol:
  name: deployment_matched
  figure: bars
  title: Deployment-matched (512 conditions, 3.84 mm)
  sweep: null
  xlabel: null
  points:
    - {x: 3.84, bank: deploy_3p84mm}
  point: null
  n: null
  residual: []
  ppo_only: []
  runs:
    - {controller: nominal}
    - {controller: residual, checkpoints: "${protocol.residual}"}
