robot without brackets
