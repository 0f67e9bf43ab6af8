# @package _global_
# LIBERO-Object on LIBERO's protocol (docs/libero.md, "LIBERO-Object on its own protocol"): the
# base actor and one PAVE round trained on scripted demos from fresh placements (the dev/demo
# splits), scored on all 50 of LIBERO's fixed init states of each of the 10 tasks (500 episodes,
# the heldout split), LIBERO's 280 max steps. Sized for success rather than for the loop's cost
# (`make libero` is the cheap loop); the sizes below are a first choice, not yet tuned on dev.
rounds: 1

sim:
  tasks: [libero_object.0, libero_object.1, libero_object.2, libero_object.3, libero_object.4,
          libero_object.5, libero_object.6, libero_object.7, libero_object.8, libero_object.9]
  # LIBERO's own observation size; rendering costs about the same at 64 px (docs/libero.md)
  image_size: 128

model:
  # DINOv2-S's middle layers (the default encoder) on 8 x 8 tokens per view: at the tiny preset's
  # 4 x 4 one token covers a fifth of the table, about the size of the groceries told apart
  encoder_image_size: 112

collect_demo:
  # the scripted expert solved 98-100% of fresh placements (docs/libero_experts.md; measured before
  # sampled placements had LIBERO's arm noise)
  episodes_per_task: 20

actor:
  steps: 4000
  # Lift is not in the task list: no curriculum
  curriculum_tasks: []
  curriculum_steps: 0
  # one training job holds the machine; the simulator stages run alone
  threads: 2

evolve:
  steps: 4000

collect_rollouts:
  episodes_per_task: 10

evaluate:
  # LIBERO's protocol: every fixed init state of every task
  episodes_per_task: 50
  gifs_per_task: 1

conditions:
  episodes_per_task: 10


robustness:
  # LIBERO-Plus's seven dimensions and LIBERO-PRO's three, on the first 5 fixed states per task
  dimensions: [camera, robot_init, language, lighting, background, sensor_noise, object_layout,
               liberopro_swap, liberopro_lan, liberopro_task]
  episodes_per_task: 5
