"""specdepth.eval"""
