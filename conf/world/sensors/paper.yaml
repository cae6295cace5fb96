# @package world
# The paper's seven obstacle sensors (Fig. 2a-b): WorldConfig's default, nothing to set.
