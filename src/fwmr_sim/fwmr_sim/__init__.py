"""PyBullet simulation of a four-wheel skid-steer robot with an RGB camera on line tracks."""
