rounds: 3
round_ids:
  '1':
    prev: '0'
  '2':
    prev: '1'
  '3':
    prev: '2'
sim:
  tasks:
  - Lift
  - Stack
  - PickPlaceCan
  image_size: 64
  horizon: {}
collect_demo:
  episodes_per_task: 100
  workers: 2
