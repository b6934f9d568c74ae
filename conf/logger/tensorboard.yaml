# needs the tensorboard package
backend: tensorboard
