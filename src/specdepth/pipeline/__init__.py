"""specdepth.pipeline"""
