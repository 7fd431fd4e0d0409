# Any other activity: configs/base.yaml as it is.
{}
