mode: nominal        # the geometric controller alone, with its own release rule
