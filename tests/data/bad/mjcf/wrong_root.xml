<model name="x"><worldbody/></model>
